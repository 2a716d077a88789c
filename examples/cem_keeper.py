"""Train a keeper against the feint striker with the cross-entropy method, in plain numpy.

The policy is linear in five features of the keeper's own observation (the
13 numbers of ``agents/policy.py``): a bias, where the ball is across the goal
from the keeper, where the striker's heading line crosses the keeper's line
(HAG's cue), and, once the ball is kicked, where it will cross that line.
Ten weights: one row gives the keeper's sideways speed (a fraction, across the
field), the other its dive (to the field's +y side above 0.5, -y below -0.5);
the keeper keeps facing the striker. CEM samples populations of weight vectors
from a Gaussian, scores each on the same trials in ``ShapingArena/Keeper-v0``
(+1 a save or a miss, -1 a goal), refits the Gaussian to the best, and prints
the curve. The trained weights are saved as JSON; then the policy plays a
tournament against feint (beside HAG) and a lockstep match on a server, as the
seat spec ``examples/cem_keeper.py:policy`` (its weights from ``$CEM_KEEPER``).

Run: .venv/bin/python examples/cem_keeper.py [--iterations 12] [--out artifacts/cem_keeper.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import arena_env

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUT = REPO / "artifacts" / "cem_keeper.json"
SPEC = "examples/cem_keeper.py:policy"
N_FEATURES = 5
HELD_OUT_SEED = 10_000  # the curve's trials, never trained on
LINE_REACH = 1.5  # m: a cue further off than this across the goal is clipped


def _clip(v: float) -> float:
    return -LINE_REACH if v < -LINE_REACH else LINE_REACH if v > LINE_REACH else v


def features(obs: np.ndarray) -> list[float]:
    """Bias; ball, heading-line and shot cues across the goal from the keeper (m); kicked.

    Plain floats: the policy runs every control tick, and numpy's per-call cost on
    five numbers would be most of the episode's time.
    """
    x, y, _, sx, sy, st, bx, by, bvx, bvy, kicked, _, _ = obs.tolist()
    heading_y = sy + math.tan(st) * (x - sx) if math.cos(st) > 0.2 else sy  # at the keeper's x
    shot_y = by + bvy * (x - bx) / bvx if kicked and bvx > 0.2 else y
    return [1.0, _clip(by - y), _clip(heading_y - y), _clip(shot_y - y), kicked]


def act(weights: np.ndarray, obs: np.ndarray) -> list[float]:
    """The action for ``obs``: walk across and dive from the weights, facing the striker."""
    theta = float(obs[2])
    phi = features(obs)
    w_walk, w_dive = weights.tolist()
    vy = math.tanh(sum(w * f for w, f in zip(w_walk, phi, strict=True)))  # + is the field's +y
    dive_field = sum(w * f for w, f in zip(w_dive, phi, strict=True))
    c, s = math.cos(theta), math.sin(theta)
    # into the keeper's own frame (it faces -x, so its left is the field's -y)
    dive = math.copysign(1.0, c * dive_field) if abs(dive_field) > 0.5 else 0.0
    turn = max(-1.0, min(1.0, 2.0 * math.remainder(math.pi - theta, 2 * math.pi)))
    return [s * vy, c * vy, turn, dive]


class Policy:
    """The seat's callable: loads the weights once, from ``$CEM_KEEPER`` or the default file."""

    def __init__(self) -> None:
        self.weights: np.ndarray | None = None

    def __call__(self, obs: np.ndarray) -> list[float]:
        if self.weights is None:
            path = Path(os.environ.get("CEM_KEEPER", DEFAULT_OUT))
            if not path.is_file():
                raise FileNotFoundError(f"no trained weights at {path}: run {__file__} first")
            self.weights = np.array(json.loads(path.read_text())["weights"])
        return act(self.weights, obs)


policy = Policy()


def evaluate(
    env: gym.Env[np.ndarray, np.ndarray], weights: np.ndarray, trials: int, seed: int
) -> float:
    """Mean keeper return over ``trials`` trials of the set seeded ``seed``."""
    total = 0.0
    for i in range(trials):
        obs, _ = env.reset(seed=seed if i == 0 else None)
        done = False
        while not done:
            obs, r, terminated, truncated, _ = env.step(np.array(act(weights, obs)))
            total += float(r)
            done = terminated or truncated
    return total / trials


def train(args: argparse.Namespace) -> tuple[np.ndarray, list[dict[str, float]]]:
    env = gym.make(arena_env.KEEPER_ID, opponent="feint", time_limit_s=30.0)
    rng = np.random.default_rng(args.seed)
    mean = np.zeros((2, N_FEATURES))
    std = np.full((2, N_FEATURES), args.init_std)
    curve = []
    for it in range(args.iterations):
        seed = args.seed * 1000 + it  # the same trials for every candidate of an iteration
        pop = mean + std * rng.standard_normal((args.population, 2, N_FEATURES))
        scores = np.array([evaluate(env, w, args.trials, seed) for w in pop])
        elite = pop[np.argsort(scores)[-args.elite :]]
        mean = elite.mean(axis=0)
        std = elite.std(axis=0) + args.noise
        # The curve: the mean policy on the same held-out trials at every iteration.
        held_out = evaluate(env, mean, args.eval_trials, HELD_OUT_SEED + args.seed)
        kept_out = (held_out + 1) / 2  # keeper return: +1 a save or a miss, -1 a goal
        curve.append(
            {"iteration": it, "population_mean": float(scores.mean()), "best": float(scores.max()),
             "held_out_return": held_out, "held_out_kept_out": kept_out}
        )  # fmt: skip
        print(
            f"iteration {it:2d}  population {scores.mean():+.2f}  best {scores.max():+.2f}  "
            f"mean policy on {args.eval_trials} held-out shots: keeps out {kept_out:.0%}",
            flush=True,
        )
    env.close()
    return mean, curve


def arena(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "arena_cli.main", *args],
        cwd=REPO, env=env, capture_output=True, text=True, check=True,
    )  # fmt: skip


def play_tournament(env: dict[str, str], sets: int, trials: int, db: Path) -> None:
    out = arena(
        "tournament", "--striker", "feint", "--keeper", f"{SPEC},hag", "--sets", str(sets),
        "--trials", str(trials), "--seed", "0", "--workers", "2", "--no-progress",
        "--db", str(db), "--json", "-", env=env,
    )  # fmt: skip
    results = json.loads(out.stdout)
    for pairing in results.get("pairings", [results]):
        rate = pairing["success_rate_mean"]
        print(f"tournament: feint vs {pairing['keeper']}: striker success {rate:.0%}")


def play_on_server(env: dict[str, str], trials: int, tmp: Path) -> None:
    import httpx

    log = (tmp / "serve.log").open("w")
    serve = subprocess.Popen(
        [sys.executable, "-m", "arena_cli.main", "serve", "--port", "0", "--no-exhibition",
         "--db", str(tmp / "serve.sqlite3"), "--log-level", "warning"],
        cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    try:
        url = None
        deadline = time.monotonic() + 60
        while url is None:
            if serve.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"arena serve did not start: {(tmp / 'serve.log').read_text()}")
            found = re.search(r"(http://127\.0\.0\.1:\d+)/", (tmp / "serve.log").read_text())
            url = found.group(1) if found else None
            time.sleep(0.1)
        body = {
            "trials": trials, "clock": "lockstep", "seed": 0,
            "striker": {"kind": "agent", "agent": "feint"},
            "keeper": {"kind": "remote_agent", "agent": "cem-keeper"},
        }  # fmt: skip
        for _ in range(100):  # the port is printed just before it answers
            try:
                r = httpx.post(f"{url}/api/matches", json=body, timeout=10)
                break
            except httpx.ConnectError:
                time.sleep(0.1)
        r.raise_for_status()
        match = f"{url}/api/matches/{r.json()['id']}"
        out = arena("agent", "--agent", SPEC, "--role", "keeper", "--url", match, "--json", "-",
                    env=env)  # fmt: skip
        got = json.loads(out.stdout)
        saves = sum(t["outcome"] != "goal" for t in got["trials"])
        print(f"server: {match}: the policy kept out {saves} of {len(got['trials'])} in lockstep")
    finally:
        serve.terminate()
        serve.wait(timeout=30)
        log.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--iterations", type=int, default=8)
    ap.add_argument("--population", type=int, default=12)
    ap.add_argument("--elite", type=int, default=3)
    ap.add_argument("--trials", type=int, default=12, help="trials per candidate (default 12)")
    ap.add_argument("--eval-trials", type=int, default=24, help="held-out trials of the curve")
    ap.add_argument("--init-std", type=float, default=2.0)
    ap.add_argument("--noise", type=float, default=0.1, help="added to the elite's std")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--play-sets", type=int, default=2, help="tournament sets (0: no play)")
    ap.add_argument("--play-trials", type=int, default=10)
    args = ap.parse_args()
    if not 1 <= args.elite <= args.population:
        ap.error("--elite must be in 1..--population")
    t0 = time.perf_counter()
    weights, curve = train(args)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps({"weights": weights.tolist(), "curve": curve, "seed": args.seed}, indent=1)
    )
    print(f"saved {args.out} after {time.perf_counter() - t0:.0f} s")
    if args.play_sets <= 0:
        return
    env = {**os.environ, "CEM_KEEPER": str(args.out.resolve())}
    with tempfile.TemporaryDirectory() as tmp:
        play_tournament(env, args.play_sets, args.play_trials, Path(tmp) / "t.sqlite3")
        play_on_server(env, args.play_trials, Path(tmp))
    print(f"done in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
