"""Train a shared conflict-resolution policy on the air-taxi env, and plot it against greedy
and MCTS (issue #28's worked example; docs/rl.md).

    pip install -e '.[rl-example]'
    python examples/train_conflict_policy.py [--minutes 8] [--out output/rl-example]

The task: scenarios/nyc with 40 air taxis, greedy assignment, one flight level. Every aircraft
flies the greedy plan (action GREEDY) unless a neighbour on its level will pass within
:data:`ENGAGE_MISS_M` in the next :data:`ENGAGE_S` if both fly straight on (computed from the
observation); then the one policy shared by all aircraft picks GREEDY, STRAIGHT, RIGHT or LEFT
(the paper's discrete turn set and the greedy plan). The policy is a linear softmax over eight
features of the observation (:func:`features`), trained by REINFORCE with a baseline (policy
gradient, numpy only; the baseline is a least-squares fit of the returns on the features): each
decision's return is the aircraft's own discounted reward (the env's terms: progress towards the
target, deliveries, and -100 per LOS / -300 per NMAC encounter it is in) over the next steps.

Every episode is a fresh demand (seed = episode number) and ``--steps`` air steps (default 180:
30 simulated minutes). The learning curve plots, per episode, LOS per agent-hour and the mean
wait, against greedy (all GREEDY) and MCTS (``BaselinePolicy(env, "mcts")``) on held-out seeds;
the trained policy (its most likely action) is evaluated on the same held-out seeds at the end.
It writes ``learning_curve.png`` and ``results.json`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from atnp_sumo.env import BaselinePolicy, parallel_env
from atnp_sumo.env.observe import GREEDY, LEFT, RIGHT, SCALE_M, STRAIGHT

SCENARIO = "scenarios/nyc"
OVERRIDES = {"air.agents": 40, "demand.passengers": 400, "control.assignment": "greedy",
             "control.flight_level": "single", "control.trajectory": "greedy"}
CHOICES = np.array([GREEDY, STRAIGHT, RIGHT, LEFT])
LOS_M = 926.0
ENGAGE_MISS_M = 2 * LOS_M  # [m] a predicted miss distance below this engages the policy ...
ENGAGE_S = 90.0  # [s] ... when the closest approach is this soon (flying straight on)
SPEED_M_S = 90.0  # scenarios/nyc's cruise speed
FEATURES = 8
GAMMA = 0.8  # per step (10 s): a manoeuvre pays within about a minute
#: the env's reward terms, reweighed: progress ten times its default, so that a step flown off
#: course costs a tenth of an LOS (with the defaults the policy buys fewer LOS with much longer
#: waits: measured in docs/rl.md)
WEIGHTS = {"progress": 10.0}
EVAL_SEEDS = (10_001, 10_002)


def features(obs: dict) -> tuple[list, np.ndarray]:
    """(engaged agents' names, their features (k, FEATURES)) from one step's observations.

    From the K neighbours of each flying aircraft, the closest approach if both flew straight
    on: time ``t*`` (clipped to [0, ENGAGE_S]) and miss distance. An aircraft is engaged when
    some neighbour's miss distance is below ENGAGE_MISS_M; the most urgent such neighbour gives
    the features: a bias, the urgency u = 1 - t*/ENGAGE_S, and u times the neighbour's side
    (left +), whether it is ahead, the side it will pass on, how close it will pass, and cos
    of its relative heading (head-on -1); plus the side of the target.
    """
    names = list(obs)
    own = np.stack([obs[a]["own"] for a in names])
    near = np.stack([obs[a]["neighbours"] for a in names]).astype(np.float64)
    target = np.stack([obs[a]["target"] for a in names])
    rx, ry = near[:, :, 1] * SCALE_M, near[:, :, 2] * SCALE_M  # [m] in our frame
    vx = SPEED_M_S * (near[:, :, 4] - 1.0)  # their velocity minus ours, in our frame
    vy = SPEED_M_S * near[:, :, 5]
    vv = np.maximum(vx**2 + vy**2, 1e-9)
    t = np.clip(-(rx * vx + ry * vy) / vv, 0.0, ENGAGE_S)
    mx, my = rx + vx * t, ry + vy * t  # where they are at the closest approach
    miss = np.hypot(mx, my)
    danger = (near[:, :, 0] > 0) & (miss < ENGAGE_MISS_M) & (own[:, :1] > 0)
    urgency = np.where(danger, 1.0 - t / ENGAGE_S, -np.inf)
    k = np.argmax(urgency, axis=1)
    engaged = np.flatnonzero(danger.any(axis=1))
    rows, k = engaged, k[engaged]
    u = urgency[rows, k]
    d = np.maximum(np.hypot(rx[rows, k], ry[rows, k]), 1.0)
    phi = np.zeros((len(rows), FEATURES))
    phi[:, 0] = 1.0
    phi[:, 1] = u
    phi[:, 2] = u * np.sign(ry[rows, k])
    phi[:, 3] = u * rx[rows, k] / d
    phi[:, 4] = u * np.clip(my[rows, k] / LOS_M, -1.0, 1.0)
    phi[:, 5] = u * (1.0 - miss[rows, k] / ENGAGE_MISS_M)
    phi[:, 6] = u * near[rows, k, 4]
    dist = np.maximum(target[rows, 3], 1e-9)
    phi[:, 7] = np.where(target[rows, 0] > 0, target[rows, 2] / dist, 0.0)
    return [names[r] for r in rows], phi


class LinearSoftmax:
    """The shared policy: p(a | phi) = softmax(W phi), with Adam on the policy gradient."""

    def __init__(self, rng: np.random.Generator, lr: float = 0.02):
        self.w = np.zeros((len(CHOICES), FEATURES))
        self.w[0, 0] = 1.0  # start near greedy: GREEDY's logit one above the turns
        self.rng = rng
        self.lr = lr
        self.m = np.zeros_like(self.w)
        self.v = np.zeros_like(self.w)
        self.t = 0

    def probabilities(self, phi: np.ndarray) -> np.ndarray:
        z = phi @ self.w.T
        z -= z.max(axis=1, keepdims=True)
        e = np.exp(z)
        return e / e.sum(axis=1, keepdims=True)

    def sample(self, phi: np.ndarray) -> np.ndarray:
        p = self.probabilities(phi)
        u = self.rng.random(len(p))[:, None]
        return np.minimum((u > np.cumsum(p, axis=1)).sum(axis=1), len(CHOICES) - 1)

    def greedy(self, phi: np.ndarray) -> np.ndarray:
        return np.argmax(self.probabilities(phi), axis=1)

    def update(self, phi: np.ndarray, chosen: np.ndarray, advantage: np.ndarray) -> None:
        p = self.probabilities(phi)
        onehot = np.eye(len(CHOICES))[chosen]
        grad = ((onehot - p) * advantage[:, None]).T @ phi / max(len(phi), 1)  # ascent
        self.t += 1
        self.m = 0.9 * self.m + 0.1 * grad
        self.v = 0.999 * self.v + 0.001 * grad**2
        m_hat = self.m / (1 - 0.9**self.t)
        v_hat = self.v / (1 - 0.999**self.t)
        self.w += self.lr * m_hat / (np.sqrt(v_hat) + 1e-8)


def episode(env, seed: int, act) -> tuple[dict, list, np.ndarray]:
    """Play one episode; ``act(names, phi) -> choice indices`` decides for the engaged agents.
    Returns (the summary's air block, the decisions [(step, agent, phi, choice)], rewards
    (steps, agents))."""
    obs, _ = env.reset(seed=seed)
    index = {name: a for a, name in enumerate(env.possible_agents)}
    decisions, rewards = [], []
    step = 0
    while env.agents:
        actions = dict.fromkeys(env.agents, int(GREEDY))
        names, phi = features(obs)
        if names:
            chosen = act(names, phi)
            for name, row, c in zip(names, phi, chosen, strict=True):
                actions[name] = int(CHOICES[c])
                decisions.append((step, index[name], row, int(c)))
        obs, reward, *_ = env.step(actions)
        rewards.append([reward.get(name, 0.0) for name in env.possible_agents])
        step += 1
    return env.unwrapped.summary()["air"], decisions, np.asarray(rewards)


def returns(rewards: np.ndarray) -> np.ndarray:
    """Discounted return of every (step, agent) from its own rewards."""
    out = np.zeros_like(rewards)
    running = np.zeros(rewards.shape[1])
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + GAMMA * running
        out[t] = running
    return out


def measure(air: dict) -> dict:
    return {"los_per_agent_hour": air["los_per_agent_hour"],
            "nmac_per_agent_hour": air["nmac_per_agent_hour"],
            "wait_mean_s": air["wait_mean_s"], "delivered": air["passengers_delivered"]}


def mean_of(results: list[dict]) -> dict:
    return {k: float(np.mean([r[k] for r in results])) for k in results[0]}


def baselines(steps: int) -> dict:
    """Greedy and MCTS on the held-out seeds."""
    out = {}
    env = parallel_env(SCENARIO, OVERRIDES, max_steps=steps)
    out["greedy"] = mean_of([measure(episode(env, s, lambda n, p: np.zeros(len(n), int))[0])
                             for s in EVAL_SEEDS])
    mcts = []
    for seed in EVAL_SEEDS:
        obs, _ = env.reset(seed=seed)
        policy = BaselinePolicy(env, "mcts")
        while env.agents:
            obs, *_ = env.step(policy(obs))
        mcts.append(measure(env.summary()["air"]))
    out["mcts"] = mean_of(mcts)
    return out


def train(minutes: float, steps: int, episodes: int | None, seed: int, weights: dict
          ) -> tuple[list, object]:
    env = parallel_env(SCENARIO, OVERRIDES, max_steps=steps, reward_weights=weights)
    policy = LinearSoftmax(np.random.default_rng(seed))
    curve = []
    start = time.perf_counter()
    k = 0
    while (episodes is None and time.perf_counter() - start < 60 * minutes) or (
            episodes is not None and k < episodes):
        air, decisions, rewards = episode(env, k, lambda n, p: policy.sample(p))
        if decisions:
            g = returns(rewards)
            step_i = np.array([d[0] for d in decisions])
            agent_i = np.array([d[1] for d in decisions])
            phi = np.stack([d[2] for d in decisions])
            chosen = np.array([d[3] for d in decisions])
            ret = g[step_i, agent_i]
            beta = np.linalg.lstsq(phi, ret, rcond=None)[0]  # the state-dependent baseline
            advantage = ret - phi @ beta
            advantage /= advantage.std() + 1e-8
            policy.update(phi, chosen, advantage)
        curve.append({"episode": k, "wall_s": time.perf_counter() - start,
                      "decisions": len(decisions), **measure(air)})
        print(f"episode {k:4d}  LOS/agent-h {air['los_per_agent_hour']:.3f}  wait "
              f"{air['wait_mean_s']:.0f} s  decisions {len(decisions):5d}  "
              f"p(greedy) {policy.probabilities(phi).mean(axis=0)[0] if decisions else 1:.2f}",
              flush=True)
        k += 1
    return curve, policy


def plot(curve: list, reference: dict, final: dict, sampled: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
    x = [c["episode"] for c in curve]
    for ax, key, label in ((axes[0], "los_per_agent_hour", "LOS per agent-hour"),
                           (axes[1], "wait_mean_s", "mean wait [s]")):
        y = np.array([c[key] for c in curve])
        ax.plot(x, y, color="#bbbbbb", lw=0.8, label="training episodes (sampled policy)")
        width = max(1, len(y) // 10)
        if len(y) >= width:
            smooth = np.convolve(y, np.ones(width) / width, mode="valid")
            ax.plot(x[width - 1:], smooth, color="C0", lw=2, label=f"mean of {width}")
        for name, colour in (("greedy", "C3"), ("mcts", "C2")):
            ax.axhline(reference[name][key], color=colour, ls="--",
                       label=f"{name} (held-out seeds)")
        ax.axhline(final[key], color="C0", ls=":", label="trained, most likely action (held-out)")
        ax.axhline(sampled[key], color="C1", ls=":", label="trained, sampled (held-out)")
        ax.set_xlabel("training episode")
        ax.set_ylabel(label)
        ax.legend(fontsize=7)
    fig.suptitle("A shared linear conflict-resolution policy (REINFORCE), nyc, 40 air taxis")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=8.0, help="training time budget")
    parser.add_argument("--episodes", type=int, default=None, help="instead of --minutes")
    parser.add_argument("--steps", type=int, default=180, help="air steps per episode")
    parser.add_argument("--seed", type=int, default=0, help="the policy's sampling generator")
    parser.add_argument("--out", type=Path, default=Path("output/rl-example"))
    parser.add_argument("--progress-weight", type=float, default=WEIGHTS["progress"],
                        help="the reward weight of progress (the env's default is 1)")
    args = parser.parse_args(argv)
    weights = {**WEIGHTS, "progress": args.progress_weight}
    args.out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    reference = baselines(args.steps)
    print("held-out baselines:", json.dumps(reference))
    curve, policy = train(args.minutes, args.steps, args.episodes, args.seed, weights)
    env = parallel_env(SCENARIO, OVERRIDES, max_steps=args.steps)
    final = mean_of([measure(episode(env, s, lambda n, p: policy.greedy(p))[0])
                     for s in EVAL_SEEDS])
    sampled = mean_of([measure(episode(env, s, lambda n, p: policy.sample(p))[0])
                       for s in EVAL_SEEDS])
    print("trained policy on the held-out seeds, most likely action:", json.dumps(final))
    print("trained policy on the held-out seeds, sampled:", json.dumps(sampled))
    results = {"baselines": reference, "trained": final, "trained_sampled": sampled,
               "curve": curve, "reward_weights": weights,
               "weights": policy.w.tolist(), "wall_s": time.perf_counter() - started}
    (args.out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    plot(curve, reference, final, sampled, args.out / "learning_curve.png")
    print(f"wrote {args.out / 'learning_curve.png'} and results.json "
          f"({results['wall_s']:.0f} s in all)")
    return results


if __name__ == "__main__":
    main()
