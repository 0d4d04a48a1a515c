"""rover-mj experiment: the paper's 15-team protocol, both arms, table, summary and figures."""

from __future__ import annotations

from .mission import add_mission_options, experiment_spec, param_flag
from .options import ints

FILES = ("teams.csv", "teams.md", "fig1_running_average.png", "fig2_paths.png")
MARKER = "summary.json"  # written last, with the digests of FILES: the completion marker
RECORDS = "records.npz"  # with --save-records: the arms' MissionRecords, with then without


def add_experiment_options(p, *, policies_required: bool = True) -> None:
    """Adds the options of one experiment (the mission's, and --teams); the sweep takes
    the same ones as the fixed values of its cells."""
    add_mission_options(p, policies_required=policies_required)
    param_flag(p, "teams")


def register(sub, common) -> None:
    p = sub.add_parser("experiment", parents=[common],
                       help="the paper's experiment: teams with and without introspection")
    add_experiment_options(p)
    p.add_argument("--out", required=True, help="folder for the table, summary and figures")
    p.add_argument("--workers", type=ints(1, 256), default=None,
                   help="processes (default: cores)")
    p.add_argument("--overwrite", action="store_true")
    p.add_argument("--save-records", action="store_true",
                   help=f"also write {RECORDS}: every mission of both arms, to film any team "
                        "later (scripts/render_missions.py --records)")
    p.set_defaults(func=run)


def run(args) -> dict:
    from rover_mj.io import (
        Staging,
        check_out_dir,
        locked_out_dir,
        provenance,
        write_text,
    )
    from rover_mj.mission.changes import PAPER_CHANGES
    from rover_mj.mission.experiment import team_table
    from rover_mj.mission.spec import prepare, run_experiment_spec
    from rover_mj.render.plots import plot_paths, plot_running_average, save_figure
    from rover_mj.tables import rows_to_csv, rows_to_markdown

    check_out_dir(args.out, overwrite=args.overwrite)
    spec = experiment_spec(args)
    changes = spec.scenario.changes if spec.scenario is not None else PAPER_CHANGES
    prepared = prepare(spec)
    with locked_out_dir(args.out, overwrite=args.overwrite) as out:
        result, summary = run_experiment_spec(spec, prepared=prepared, progress=True)
        rows = team_table(result)
        with Staging(out, MARKER) as stage:
            write_text(stage.path("teams.csv"), rows_to_csv(rows))
            write_text(stage.path("teams.md"),
                       rows_to_markdown(markdown_rows(rows, result, changes)))
            k = summary["figure_team"]
            save_figure(plot_running_average(result.with_intro[k], result.without_intro[k],
                                             title=f"Team {k}: running average of the team "
                                                   "signal"),
                        stage.path("fig1_running_average.png"))
            save_figure(plot_paths(result.with_intro[k], result.without_intro[k]),
                        stage.path("fig2_paths.png"))
            if args.save_records:
                from rover_mj.mission.records import save_records

                save_records(stage.path(RECORDS), result.with_intro + result.without_intro)
            summary["provenance"] = provenance()
            summary = stage.commit(summary)
    print_summary(summary, changes)
    extra = (RECORDS,) if args.save_records else ()
    print(f"wrote {out}/{', '.join(FILES + extra + (MARKER,))}")
    return summary


def load_summary(out) -> dict:
    """Returns the summary.json of a complete experiment folder, after checking the digest
    of every file it lists; raises FileNotFoundError or ValueError for an incomplete or
    mixed folder."""
    from pathlib import Path

    from rover_mj.io import check_digest, read_marker

    out = Path(out)
    marker = out / MARKER
    summary = read_marker(marker, "an experiment folder")
    for name in FILES:
        check_digest(out / name, summary, marker)
    return summary


# teams.md's columns for a first change other than the target's (the paper's columns on
# the target do not apply): the change, the requests, and the objective after it.
CHANGE_COLUMNS = ("team", "members", "change", "change_time", "n_requests", "request_times",
                  "first_request_delay", "requests_before_change", "rovers_on_objective_end",
                  "rovers_on_objective_end_without", "mean_g_hat_after_change",
                  "mean_g_hat_after_change_without")


def markdown_rows(rows: list[dict], result, changes) -> list[dict]:
    """teams.md's rows (``rows`` from team_table): as they are for the paper's change; where
    a change is not the target's, with each team's rovers on the new objective at the end
    of both arms, and, where the first change is not the target's, with the change's
    columns alone (:data:`CHANGE_COLUMNS`)."""
    if all(c.kind == "target" for c in changes):
        return rows
    out = []
    for row, a, b in zip(rows, result.with_intro, result.without_intro, strict=True):
        row = {**row, "change": changes[0].kind,
               "rovers_on_objective_end": a.summary()["rovers_on_objective_end"],
               "rovers_on_objective_end_without": b.summary()["rovers_on_objective_end"]}
        out.append(row if changes[0].kind == "target" else {k: row[k] for k in CHANGE_COLUMNS})
    return out


def change_text(change) -> str:
    """A change and its time in words: "values at t = 250 s"."""
    return change.kind + (" at the target's first sight" if change.at is None
                          else f" at t = {change.at} s")


def print_summary(s: dict, changes=None) -> None:
    """Prints the summary's table: the paper's rows, and the rows of the scenario's
    ``changes`` (default: the paper's) where they are not the target's: the first change
    and its time, the rovers on the new objective at the end, instead of the paper's
    target rows where the first change is not the target's."""
    from rover_mj.mission.changes import PAPER_CHANGES
    from rover_mj.mission.statistics import ASK_WITHIN

    changes = changes or PAPER_CHANGES
    first = changes[0]
    p = s["paper"]
    print(f"{s['teams']} teams on {s['backend']}, {s['seconds']:.1f} s (both arms)")
    print(f"  {'':34s}{'ours':>6s}{'paper':>7s}")
    print(f"  {'asked exactly once':34s}{s['asked_once']:6d}{p['asked_once']:7d}")
    print(f"  {'never asked':34s}{s['asked_never']:6d}{p['asked_never']:7d}")
    unseen = "  of them: target never seen" if first.kind == "target" else \
        "  of them: no change came"
    print(f"  {unseen:34s}{s['asked_never_target_unseen']:6d}"
          f"{p['asked_never']:7d}")
    print(f"  {'asked more than once':34s}{s['asked_more_than_once']:6d}"
          f"{p['asked_more_than_once']:7d}")
    print(f"  {'requests before the change':34s}{s['requests_before_change']:6d}"
          f"{p['requests_before_change']:7d}")
    if first.kind != "target":
        print(f"  first change: {change_text(first)}, in {s['target_seen']} of "
              f"{s['teams']} teams")
    on = s.get("changed_fraction_rovers_on_objective_end")
    if on is not None and any(c.kind != "target" for c in changes):
        new = "new " if any(c.kind in ("values", "blocked") for c in changes) else ""
        print(f"  rovers on the {new}objective at the end: {100 * on:.0f} % with "
              f"introspection, "
              f"{100 * s['changed_fraction_rovers_on_objective_end_without']:.0f} % without")
    post = s.get("changed_post_change_g_hat")
    oracle = s.get("changed_post_change_g_hat_oracle")
    if post is not None and (first.kind != "target" or oracle is not None or s["replans"]):
        line = (f"  post-change G-hat ({s['changed']} teams): {post:.2f} with "
                f"introspection, {s['changed_post_change_g_hat_without']:.2f} without")
        if oracle is not None:
            line += f", {oracle:.2f} the oracle ({100 * post / max(oracle, 1e-300):.0f} %)"
        print(line)
    arms = s.get("arms", {})
    if "ask_at_once" in arms:
        oracle = arms.get("oracle", {}).get("post_change_g_hat")
        print(f"  {'arm':22s}{'requests':>9s}{'before':>7s}{'adjust':>7s}{'delay':>7s}"
              f"{'G-hat':>8s}{'of oracle':>10s}   (per changed team; delay: median s "
              "to realigned networks)")
        for name in ("without", "ask_at_once", "with", "oracle"):
            if name not in arms:
                continue
            a = arms[name]
            share = "-" if not oracle else f"{100 * a['post_change_g_hat'] / oracle:.0f} %"
            delay = a["median_delay_to_realignment"]
            label = {"with": "adjust, then ask", "ask_at_once": "ask at once",
                     "without": "without introspection", "oracle": "oracle"}[name]
            print(f"  {label:22s}{a['requests_per_changed_team']:9.2f}"
                  f"{a['requests_before_change']:7d}{a['adjustments_per_changed_team']:7.2f}"
                  f"{'-' if delay is None else f'{delay:g}':>7s}"
                  f"{a['post_change_g_hat']:8.2f}{share:>10s}")
    if s.get("replans"):
        print(f"  replans: {s['replans']}, median {s['replan_seconds_median']:.2f} s, "
              f"longest {s['replan_seconds_max']:.2f} s")
    if s["target_seen"] and first.kind == "target":
        print(f"  target seen by {s['target_seen']} teams; of them "
              f"{100 * s[f'seen_asked_within_{ASK_WITHIN}']:.0f} % asked within "
              f"{ASK_WITHIN} s, median requests {s['seen_median_requests']:g}")
        print(f"  rovers that reached the target: "
              f"{100 * s['seen_fraction_rovers_reached']:.0f} % with introspection, "
              f"{100 * s['seen_fraction_rovers_reached_without']:.0f} % without")
        print(f"  rovers at the target at the end: "
              f"{100 * s['seen_fraction_rovers_at_target_end']:.0f} % with introspection, "
              f"{100 * s['seen_fraction_rovers_at_target_end_without']:.0f} % without; teams "
              f"converged {s['seen_converged']} with, {s['seen_converged_without']} without")
    if s.get("coupling", 1) > 1:
        print(f"  G-hat (eq. 5, coupling {s['coupling']}), team mean: {s['mean_g_hat']:.3f} "
              f"with introspection, {s['mean_g_hat_without']:.3f} without")
