"""The console table printed after each scenario."""

from __future__ import annotations


def _f(v, fmt: str = "{:.3f}") -> str:
    return "—" if v is None else fmt.format(v)


def scenario_table(metrics: dict) -> str:
    head = (f"{'controller':11s} {'status':9s} {'rmse x':>7s} {'rmse y':>7s} {'rmse z':>7s} {'max|e|xyz':>9s} "
            f"{'settle z':>8s} {'ovs z%':>7s} {'TV T N/s':>9s} {'TV τx':>8s} {'HF T':>6s} {'reach σz':>8s} "
            f"{'wall s':>6s} {'RTF':>5s}")
    lines = [f"{metrics['scenario']} [{metrics['config']}] seed {metrics['seed']}, {metrics['duration_s']:.2f} s",
             head, "-" * len(head)]
    for name, m in metrics["controllers"].items():
        ch, inp, sig = m["channels"], m["inputs"], m["sigma"]
        status = "DIVERGED" if m["diverged"] else "ok"
        if ch["x"] is None:
            lines.append(f"{name:11s} {status:9s}")
            continue
        emax = max(ch[c]["max_abs"] for c in ("x", "y", "z"))
        rtf = m["sim_s"] / m["wall_s"] if m["wall_s"] > 0 else None
        lines.append(
            f"{name:11s} {status:9s} {_f(ch['x']['rmse']):>7s} {_f(ch['y']['rmse']):>7s} {_f(ch['z']['rmse']):>7s} "
            f"{_f(emax, '{:.2f}'):>9s} {_f(ch['z']['settling_s'], '{:.2f}'):>8s} "
            f"{_f(ch['z']['overshoot_pct'], '{:.1f}'):>7s} {_f(inp['thrust']['tv_per_s'], '{:.0f}'):>9s} "
            f"{_f(inp['tau_x']['tv_per_s'], '{:.1f}'):>8s} {_f(inp['thrust']['hf_share'], '{:.2f}'):>6s} "
            f"{_f(sig['z']['reach_s'], '{:.3f}'):>8s} {m['wall_s']:6.2f} {_f(rtf, '{:.0f}'):>5s}")
    if any(m["diverged"] for m in metrics["controllers"].values()):
        lines.append("DIVERGED runs stopped early; their figures cover the flown part only (sim_s).")
    return "\n".join(lines)
