"""``bob bench ik``: closed-form throughput and latency, NLP solve times and success."""

from __future__ import annotations

import time

import numpy as np

from bob_opt.bench.common import reachable_targets, summary_ms, time_call
from bob_opt.ik.closed_form import inverse_kinematics, solve_closed_form
from bob_opt.ik.nlp import nlp_solver
from bob_opt.model.arm_model import default_model


def run(n_batch: int = 100_000, n_nlp: int = 1000, tool: str = "standard", seed: int = 0,
        warm_noise: float = 0.05, echo=print) -> dict:
    """Measure and print; returns the figures as a dict."""
    model = default_model()
    p, phi, q = reachable_targets(model, tool, max(n_nlp, 1000), seed)
    rng = np.random.default_rng(seed + 1)
    idx = rng.integers(0, len(p), n_batch)
    pb, phib = p[idx], phi[idx]
    solve_closed_form(pb[:10], phib[:10], tool=tool)  # warm caches
    batch_t = np.median(time_call(lambda: solve_closed_form(pb, phib, tool=tool), 7))
    single = time_call(lambda: inverse_kinematics(p[0], phi[0], tool=tool), 2000)
    figures = {
        "closed_form_poses_per_s": n_batch / batch_t,
        "closed_form_single_us": float(np.median(single) * 1e6),
    }
    echo(f"closed form, batched over {n_batch} targets: {figures['closed_form_poses_per_s']:,.0f}"
         f" poses/s ({batch_t * 1e3:.1f} ms per batch)")
    echo(f"closed form, single call: median {figures['closed_form_single_us']:.1f} us")

    t0 = time.perf_counter()
    solver = nlp_solver(model, tool, pitch_free=False)
    solver.solve(p[0], phi[0], q[0])
    echo(f"NLP build + first solve: {(time.perf_counter() - t0) * 1e3:.1f} ms (once per tool)")
    for mode in ("warm", "cold"):
        solves: list[float] = []
        ok, err, same_branch = 0, 0.0, 0
        for i in range(n_nlp):
            q0 = q[i] + rng.normal(0.0, warm_noise, 4) if mode == "warm" else None
            res = solver.solve(p[i], phi[i], q0)
            solves.append(res.solve_time)
            if res.success:
                ok += 1
                same_branch += bool(np.abs(res.q - q[i]).max() < 1e-6)
                err = max(err, float(np.abs(res.q - q[i]).max()))
        times = np.array(solves)
        figures[f"nlp_{mode}_median_ms"] = float(np.median(times) * 1e3)
        figures[f"nlp_{mode}_p95_ms"] = float(np.percentile(times, 95) * 1e3)
        figures[f"nlp_{mode}_success"] = ok / n_nlp
        start = (f"warm start = solution + N(0, {warm_noise} rad)" if mode == "warm"
                 else "cold start = fixed initial guesses")
        figures[f"nlp_{mode}_same_branch"] = same_branch / n_nlp
        agreement = (f"max |q - closed form| {err:.1e} rad" if mode == "warm"
                     else f"on the closed form's solution {same_branch}/{n_nlp}")
        echo(f"NLP {mode} ({start}): {summary_ms(times)}, success {ok}/{n_nlp}, {agreement}")
    return figures
