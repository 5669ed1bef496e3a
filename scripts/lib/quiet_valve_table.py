#!/usr/bin/env python3
"""The "quiet valve, one part at a time" section of docs/envelope.md (scripts/envelope), from
the sweep.csv of docs/envelope/quiet-valve.toml: per law, one row per variant of that file in
its order (the parts added one at a time, then the whole quiet valve less one part, then the
quiet valve plus the acceleration filter it leaves out), with the
u total variation at each noise of grid "noise", the max error and the time all four Q_hat
take to stay within 5 % at the requirement's noise, whether the row meets the requirement
there, and error and u TV at each mass of grid "mass". The requirement's reference is the law's
exact-measurement run (grid "exact", variant <law>-exact).

  quiet_valve_table.py SWEEP_CSV LINK_DIR MODEL_MD

LINK_DIR: the sweep's folder relative to the page (for the links to its sweep.md and
sweep.csv); MODEL_MD: docs/model.md relative to the page.
"""
import csv
import sys

NOISE = 2.0          # the requirement's sensor noise scale
TV_FACTOR = 2.0      # u TV within this many times the exact case's
MAX_ERROR_MM = 8.0   # max |y - y_d| after 2 s
Q_WITHIN_MS = 1000.0  # all four Q_hat within 5 % by then
# a cell of the load columns in bold: beyond the envelope's "works" (docs/envelope/default.toml)
WORKS_ERROR_MM, WORKS_U_TV = 12.0, 100.0
LAWS = [("vsc", "variable-structure law (eqs. 15-16)"), ("prop", "proportional law (eq. 14)")]
# what each variant's name (less the law) means
STEPS = {
    "0-paper": "the paper's estimation (none of the parts)",
    "1-pressure-observer": "+ pressure observer, 50 rad/s",
    "2-law-position": "+ the laws on the observer's position",
    "3-observer-70": "+ motion observer at 70 rad/s (from 100)",
    "4-quiet": "+ friction adaptation = **the quiet valve**",
    "quiet-no-pressure-observer": "the quiet valve less the pressure observer",
    "quiet-no-law-position": "the quiet valve less the observer's position",
    "quiet-no-observer-70": "the quiet valve less the 70 rad/s (observer at 100)",
    "quiet-acceleration-filter": "the quiet valve + acceleration filter, 100 rad/s (left out)",
}


def short(v: float) -> str:
    """About 3 significant digits, like the sweep's tables."""
    if v != v:
        return "-"
    if v == 0 or abs(v) >= 1000:
        return f"{v:.0f}"
    if abs(v) >= 100:
        return f"{v:.0f}"
    if abs(v) >= 10:
        return f"{v:.1f}"
    return f"{v:.2f}"


def num(row, key):
    text = row.get(key, "")
    return float(text) if text not in ("", None) else float("nan")


def main():
    path, link, model = sys.argv[1], sys.argv[2], sys.argv[3]
    rows = list(csv.DictReader(open(path, newline="")))
    order = []
    for r in rows:
        if r["variant"] not in order:
            order.append(r["variant"])

    def find(grid, variant, **axes):
        for r in rows:
            if r["grid"] == grid and r["variant"] == variant and all(
                float(r[k]) == v for k, v in axes.items()
            ):
                return r
        return None

    noises = sorted({float(r["sensor_noise_scale"]) for r in rows if r["grid"] == "noise"})
    masses = sorted({float(r["mass_kg"]) for r in rows if r["grid"] == "mass"})
    out = []
    exact_tv = {}
    for law, _ in LAWS:
        r = find("exact", f"{law}-exact")
        exact_tv[law] = num(r, "u_total_variation") if r else float("nan")
    out.append(
        f"Each design choice of the [quiet valve]({model}#quiet-valve) on its own: the "
        "estimated paper scenario (`paper-{vsc,prop}-under50-estimated`, 10 s) at "
        + ", ".join(f"{n:g}x" for n in noises)
        + " the sensor noise, the parts added one at a time (each row keeps the ones above it), "
        "then the whole quiet valve less one part, and last the quiet valve plus the "
        "acceleration filter (100 rad/s), the option left out of it. The requirement "
        "(issue 19), at "
        f"{NOISE:g}x noise: u total variation after 2 s within {TV_FACTOR:g}x the exact-"
        f"measurement case's (here {short(exact_tv['vsc'])} for `paper-vsc-under50`, "
        f"{short(exact_tv['prop'])} for `paper-prop-under50`: at most "
        f"{short(TV_FACTOR * exact_tv['vsc'])} and {short(TV_FACTOR * exact_tv['prop'])}), "
        f"max error after 2 s <= {MAX_ERROR_MM:g} mm, and all four Q_hat within 5 % by "
        f"{Q_WITHIN_MS / 1000:g} s, for both laws. The last columns repeat the row at "
        f"{NOISE:g}x noise on other loads (the controller keeps assuming 1.5 kg; in bold "
        f"where it leaves the envelope's ok: error > {WORKS_ERROR_MM:g} mm or u TV > "
        f"{WORKS_U_TV:g}). All runs: "
        f"[`quiet-valve/sweep.md`]({link}/sweep.md), [`sweep.csv`]({link}/sweep.csv).\n"
    )
    for law, title in LAWS:
        variants = [v for v in order if v.startswith(f"{law}-") and v != f"{law}-exact"]
        if not variants:
            continue
        bound = TV_FACTOR * exact_tv[law]
        out.append(f"**{title}** (u TV bound {short(bound)}):\n")
        head = ["step"] + [f"u TV {n:g}x" for n in noises]
        head += [f"max err {NOISE:g}x [mm]", f"Q_hat 5 % {NOISE:g}x [ms]", "meets it"]
        head += [f"{m:g} kg: err [mm] / u TV" for m in masses]
        out.append("| " + " | ".join(head) + " |")
        out.append("|" + "---|" * len(head))
        for v in variants:
            step = v[len(law) + 1:]
            cells = [STEPS.get(step, f"`{v}`")]
            for n in noises:
                r = find("noise", v, sensor_noise_scale=n)
                cells.append(short(num(r, "u_total_variation")) if r else "-")
            r = find("noise", v, sensor_noise_scale=NOISE)
            if r is None:
                cells += ["-", "-", "-"]
            else:
                tv, err = num(r, "u_total_variation"), num(r, "max_abs_err_mm_after_2s")
                within = num(r, "q_all_within_5pct_ms")
                misses = []
                if r["final_state"] != "running":
                    misses.append(r["final_state"])
                if not tv <= bound:
                    misses.append(f"u TV > {short(bound)}")
                if not err <= MAX_ERROR_MM:
                    misses.append(f"error > {MAX_ERROR_MM:g} mm")
                if not within <= Q_WITHIN_MS:
                    misses.append(f"Q_hat > {Q_WITHIN_MS:g} ms")
                cells.append(short(err))
                cells.append(f"{within:.0f}" if within == within else "never")
                cells.append("**yes**" if not misses else "no: " + ", ".join(misses))
            for m in masses:
                r = find("mass", v, mass_kg=m)
                if r is None:
                    cells.append("-")
                elif r["final_state"] != "running":
                    cells.append(r["final_state"])
                else:
                    err, tv = num(r, "max_abs_err_mm_after_2s"), num(r, "u_total_variation")
                    cell = f"{short(err)} / {short(tv)}"
                    worse = not (err <= WORKS_ERROR_MM and tv <= WORKS_U_TV)
                    cells.append(f"**{cell}**" if worse else cell)
            out.append("| " + " | ".join(cells) + " |")
        out.append("")
    print("\n".join(out))


if __name__ == "__main__":
    main()
