"""N environments in N subprocesses, stepped together: ``EnvPool``.

libsumo holds one simulation per process, so envs with ``sumo=True`` cannot share one; each
worker here is a process of its own (started by ``spawn``: nothing of the parent's SUMO or
threads is inherited) holding one env, and with ``sumo=True`` its own libsumo. Commands go out
to every worker before any answer is read, so the N envs step at the same time (one core each).

::

    from atnp_sumo.env.vector import EnvPool

    with EnvPool("scenarios/nyc", {"air.agents": 10}, n=2, sumo=True) as pool:
        observations, infos = pool.reset(seed=1)          # env k gets seed 1 + k
        while pool.running():
            actions = [{a: space.sample() for a, space in pool.action_spaces(k).items()}
                       for k in range(pool.n)]
            observations, rewards, terminations, truncations, infos = pool.step(actions)
        print([s["air"]["passengers_delivered"] for s in pool.summaries()])

An env whose episode has ended answers ``step`` with empty dicts until it is reset
(``pool.reset(seed, indices=[k])``). Every worker ends with the pool (``close()``, the ``with``
block, or the parent's exit: the workers are daemons).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
from collections.abc import Mapping, Sequence
from typing import Any


def _worker(connection, scenario, overrides, kwargs, index: int = 0) -> None:
    from atnp_sumo.env.core import parallel_env

    environment = None
    seeded = False
    try:
        environment = parallel_env(scenario, overrides, **kwargs)
        connection.send(("ok", (environment.possible_agents,
                                {a: environment.action_space(a)
                                 for a in environment.possible_agents})))
        while True:
            command, argument = connection.recv()
            if command == "reset":
                if argument is None and not seeded:
                    # never seeded: env k starts from the scenario's seed + k, so the pool's
                    # envs play different episodes (and env 0 the scenario's own)
                    argument = environment.unwrapped.scenario["seed"] + index
                seeded = True
                answer = environment.reset(seed=argument)
            elif command == "step":
                ended = ({}, {}, {}, {}, {})
                answer = environment.step(argument) if environment.agents else ended
            elif command == "summary":
                answer = environment.summary()
            elif command == "render":
                answer = environment.render()
            elif command == "agents":
                answer = list(environment.agents)
            elif command == "close":
                break
            else:
                raise ValueError(f"unknown command {command!r}")
            connection.send(("ok", answer))
    except KeyboardInterrupt:
        pass
    except Exception as error:  # handed to the parent, which raises it
        connection.send(("error", f"{type(error).__name__}: {error}"))
    finally:
        if environment is not None:
            environment.close()
        connection.close()


class EnvPool:
    """``n`` envs ``parallel_env(scenario, overrides, **kwargs)``, one per subprocess."""

    def __init__(self, scenario, overrides: Mapping[str, Any] | None = None, *, n: int = 2,
                 **kwargs):
        if not (isinstance(n, int) and n >= 1):
            raise ValueError(f"n must be a whole number >= 1, got {n!r}")
        context = mp.get_context("spawn")
        self.n = n
        self._connections = []
        self._processes = []
        try:
            for index in range(n):
                parent, child = context.Pipe()
                process = context.Process(target=_worker, daemon=True,
                                          args=(child, scenario, dict(overrides or {}),
                                                kwargs, index))
                process.start()
                child.close()
                self._connections.append(parent)
                self._processes.append(process)
            ready = self._gather()
        except BaseException:
            self.close()
            raise
        self.possible_agents = ready[0][0]
        self._spaces = [spaces for _, spaces in ready]

    def action_spaces(self, k: int) -> dict:
        """The action space of each agent of env ``k`` (the same for all envs)."""
        return self._spaces[k]

    def _send(self, command: str, arguments: Sequence, indices: Sequence[int]) -> None:
        for k, argument in zip(indices, arguments, strict=True):
            self._connections[k].send((command, argument))

    def _gather(self, indices: Sequence[int] | None = None) -> list:
        answers = []
        for k in (range(self.n) if indices is None else indices):
            try:
                status, answer = self._connections[k].recv()
            except EOFError:
                raise RuntimeError(f"env worker {k} ended unexpectedly") from None
            if status == "error":
                raise RuntimeError(f"env worker {k}: {answer}")
            answers.append(answer)
        return answers

    def _call(self, command: str, arguments: Sequence, indices: Sequence[int]) -> list:
        self._send(command, arguments, indices)
        return self._gather(indices)

    def reset(self, seed: int | None = None, indices: Sequence[int] | None = None):
        """Reset the envs (all, or ``indices``): env ``k`` gets ``seed + k`` (None: each its
        own next seed; the first time, the scenario's seed + k). Returns (observations,
        infos), lists over those envs."""
        indices = list(range(self.n)) if indices is None else list(indices)
        seeds = [None if seed is None else seed + k for k in indices]
        answers = self._call("reset", seeds, indices)
        return [a[0] for a in answers], [a[1] for a in answers]

    def step(self, actions: Sequence[Mapping]):
        """One step of every env with its actions; five lists over the envs."""
        answers = self._call("step", list(actions), range(self.n))
        return tuple([a[i] for a in answers] for i in range(5))

    def running(self) -> bool:
        """Whether some env's episode is still going."""
        return any(self._call("agents", [None] * self.n, range(self.n)))

    def summaries(self) -> list[dict]:
        return self._call("summary", [None] * self.n, range(self.n))

    def render(self) -> list:
        return self._call("render", [None] * self.n, range(self.n))

    def close(self) -> None:
        """Ends every worker (safe to call twice)."""
        for connection in self._connections:
            with contextlib.suppress(OSError, ValueError):  # that worker is gone already
                connection.send(("close", None))
        for process in self._processes:
            process.join(timeout=30)
            if process.is_alive():
                process.kill()
                process.join()
        for connection in self._connections:
            connection.close()
        self._connections, self._processes = [], []

    def __enter__(self) -> EnvPool:
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False
