"""examples/train_conflict_policy.py: a few hundred steps of it (CI), and its policy gradient
against finite differences."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

pytest.importorskip("pettingzoo")


@pytest.fixture(scope="module")
def example(project_dir):
    path = project_dir / "examples" / "train_conflict_policy.py"
    spec = importlib.util.spec_from_file_location("train_conflict_policy", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_gradient_is_that_of_the_log_probability(example):
    rng = np.random.default_rng(3)
    policy = example.LinearSoftmax(rng)
    policy.w = rng.normal(size=policy.w.shape)
    phi = rng.normal(size=(5, example.FEATURES))
    chosen = rng.integers(0, len(example.CHOICES), 5)
    advantage = rng.normal(size=5)

    def objective(w):
        policy.w = w
        p = policy.probabilities(phi)
        return float(np.mean(advantage * np.log(p[np.arange(5), chosen])))

    w0 = policy.w.copy()
    numeric = np.zeros_like(w0)
    for index in np.ndindex(w0.shape):
        step = np.zeros_like(w0)
        step[index] = 1e-6
        numeric[index] = (objective(w0 + step) - objective(w0 - step)) / 2e-6
    policy.w = w0.copy()
    p = policy.probabilities(phi)
    onehot = np.eye(len(example.CHOICES))[chosen]
    analytic = ((onehot - p) * advantage[:, None]).T @ phi / 5
    np.testing.assert_allclose(analytic, numeric, rtol=1e-5, atol=1e-8)
    policy.update(phi, chosen, advantage)  # Adam's first step moves every weight by ~lr
    assert np.allclose(np.abs(policy.w - w0), policy.lr, rtol=1e-3)


def test_a_few_hundred_steps_of_the_example(example, project_dir, tmp_path, monkeypatch):
    monkeypatch.chdir(project_dir)
    results = example.main(["--episodes", "3", "--steps", "60", "--out", str(tmp_path)])
    assert len(results["curve"]) == 3 and all(c["decisions"] > 0 for c in results["curve"])
    assert results["weights"] != example.LinearSoftmax(np.random.default_rng(0)).w.tolist()
    base = results["baselines"]
    assert base["mcts"]["los_per_agent_hour"] < base["greedy"]["los_per_agent_hour"]
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["trained"] == results["trained"]
    assert (tmp_path / "learning_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
