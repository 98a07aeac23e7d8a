"""The jets' plan, replayed offline against the closed-loop twin's truth (docs/jets.md, "Fire
time, replayed offline").

    .venv/bin/python tools/plan_replay.py record OUT.pkl [--minutes 6] [--seed 0]
        [--speed-changes]
    .venv/bin/python tools/plan_replay.py replay OUT.pkl [OUT2.pkl ...] [--worst 10]
        [--raw-cut-samples]

`record` runs the closed loop (`sim/loop.py`, no task change) once, in real time, and keeps
what the plan is made of: each camera frame's speed samples as the tracker handed them to
BeltMotion, every observation of every track that frame (along, across, clipped, coasted), each
anterior track's observations when it finished, and when each decision came. The tracker and
the jet stage are wrapped at run time for that, in this process only.

`replay` feeds those samples through the daemon's own `BeltMotion` and `Schedule` (no clock but
the frames' stamps, so it is deterministic and takes seconds), marks each finished track as
`Tracker._summary` does, and plans EVERY anterior track matched to a belt object, not only
those the gate let fire, so the plan error (planned arrival at the jet line at the commit,
minus the moment the object's centre truly crossed it) is measured over hundreds of objects.
Cut-blob samples go through `BeltMotion.coarse_sample` as the tracker now passes them. Each
error is split (cm, positive: the daemon believes the object further on, so fires early) into
the mark (its detected centre against the truth's circle, over its views), the odometer's drift
from its views to the last measured tick, and the extrapolation beyond that tick. The plan error
is also given over the objects through whose passage the loop never went STALL_S without a
frame (a recording made on a loaded machine skips ticks; no estimator measures what no frame
saw).
"""

from __future__ import annotations

import argparse
import bisect
import pickle
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from daemon.jets.schedule import Schedule
from daemon.jets.stage import JetStage
from daemon.runtime.pipeline import Camera
from daemon.sim.loop import LoopOptions, loop_config, run_loop
from daemon.sim.scenario import SimOptions, plan
from daemon.timebase import Clocks
from daemon.vision.belt import BeltMotion
from daemon.vision.belt_flow import FlowScale
from daemon.vision.track import Tracker

STALL_S = 0.2  # three frame intervals at 15 fps without a frame: the loop stalled


def record(out: Path, minutes: float, seed: int, speed_changes: bool) -> None:
    frames: list[Any] = []
    finished: dict[int, Any] = {}
    decided: dict[int, float] = {}
    update, finish, predicted = Tracker.update, Tracker._finish, JetStage._predicted

    measure_belt = Camera.measure_belt

    def rec_measure_belt(self: Camera, belt: BeltMotion, t: float, update: Any) -> None:
        measure_belt(self, belt, t, update)
        # The flow of this frame for the record, whether the daemon asked for it or not (the
        # same two frames, spectra kept: only the flow's measured/refused counts see it twice).
        v = self.flow.measure() if self.flow is not None else None
        cam, t_frame, *rest = frames[-1]
        assert (cam, t_frame) == (self.tracker.camera, t)
        frames[-1] = (cam, t_frame, *rest[:2], v, update.whole_views)

    def rec_update(self: Tracker, frame: int, t: float, blobs: Any, crops: Any = None) -> Any:
        up = update(self, frame, t, blobs, crops)
        g = self.geom
        obs = [(tr.id, g.along_cm(o.blob.cx, o.blob.cy), g.across_cm(o.blob.cx, o.blob.cy),
                o.blob.clipped, o.blob.ends_clipped, o.coasted)
               for tr in self.active for o in tr.obs[-1:] if o.frame == frame]
        frames.append((self.camera, t, list(up.speed_samples), obs))
        return up

    def rec_finish(self: Tracker, track: Any, out: Any) -> None:
        n = len(out.finished)
        finish(self, track, out)
        if len(out.finished) > n and self.camera == "anterior":
            g = self.geom
            finished[track.id] = (track.obs[-1].t, [
                (o.t, g.along_cm(o.blob.cx, o.blob.cy), g.across_cm(o.blob.cx, o.blob.cy),
                 o.blob.clipped) for o in track.obs])

    def rec_predicted(self: JetStage, e: Any, t: float) -> None:
        predicted(self, e, t)
        decided[int(e["track"])] = t

    Tracker.update, Tracker._finish = rec_update, rec_finish  # type: ignore[method-assign]
    Camera.measure_belt = rec_measure_belt  # type: ignore[method-assign]
    JetStage._predicted = rec_predicted  # type: ignore[method-assign]
    opts = LoopOptions(minutes=minutes, seed=seed, change_to=None, speed_changes=speed_changes)
    with tempfile.TemporaryDirectory() as tmp:
        r = run_loop(opts, Path(tmp), say=lambda s: print(s, flush=True))
    print("\n".join(r.report()))
    with open(out, "wb") as f:
        pickle.dump({"opts": opts, "objects": [(o.id, o.mark_cm, o.across_cm, o.radius_cm)
                                               for o in r.objects],
                     "frames": frames, "finished": finished, "decided": decided,
                     "recorded": time.strftime("%Y-%m-%d %H:%M")}, f)


def replay(path: Path, coarse: bool = True,
           texture_flow: str = "without-whole-views") -> list[dict[str, float]]:
    with open(path, "rb") as f:
        d = pickle.load(f)
    o: LoopOptions = d["opts"]
    p = plan(SimOptions(minutes=o.minutes, seed=o.seed, task=o.task, fps=o.fps,
                        px_per_cm=o.px_per_cm, width=o.width, height=o.height,
                        distance_cm=o.distance_cm, speed_changes=o.speed_changes))
    travel = np.asarray(p.belt.travel_cm, float)
    speed = np.asarray(p.belt.speed_cm_s, float)
    tk = np.arange(len(travel)) / o.fps

    def world(t: float) -> float:
        return float(np.interp(t, tk, travel))

    def crossing(x: float) -> float | None:  # as the twin's truth has it (sim/loop.py)
        i = int(np.searchsorted(travel, x))
        if i == 0 or i >= len(travel):
            return None
        return (i - 1 + (x - travel[i - 1]) / (travel[i] - travel[i - 1])) / o.fps

    objs = sorted(d["objects"], key=lambda x: x[1])
    marks = [x[1] for x in objs]
    matched: dict[int, Any] = {}  # track -> object, by the truth's travel at its full views
    for tid, (_, obs) in d["finished"].items():
        full = [x for x in obs if not x[3]]
        if not full:
            continue
        wm = float(np.median([world(x[0]) - x[1] for x in full]))
        ac = float(np.median([x[2] for x in full]))
        i = bisect.bisect_left(marks, wm)
        near = objs[max(0, i - 5): i + 5]
        best = min(near, key=lambda ob: (ob[1] - wm) ** 2 + (ob[2] - ac) ** 2)
        if abs(best[1] - wm) < 2.0 and abs(best[2] - ac) < 3.0:
            matched[tid] = best
    cfg = loop_config(o, (0, 0, o.width, o.height), 1502)
    assert cfg.io is not None
    valve = cfg.io.valve_response_ms / 1000.0
    belt = BeltMotion(cfg.belt.speed_cm_s)
    sched = Schedule(cfg.jets, Clocks(o.fps, belt), valve)
    ends: dict[float, list[int]] = {}
    for tid, (t_end, _) in d["finished"].items():
        if tid in matched:
            ends.setdefault(round(t_end, 6), []).append(tid)
    pending: list[tuple[float, int]] = []
    mark_of: dict[int, float] = {}
    at_commit: dict[int, tuple[float, float, float, float]] = {}
    scales: dict[str, FlowScale] = {}
    for cam, t, samples, obs, *flow_whole in d["frames"]:
        if cam == "anterior":
            for tid in ends.pop(round(t, 6), []):  # Tracker._summary, before this tick
                tobs = d["finished"][tid][1]
                views = [x for x in tobs if not x[3]] or tobs
                mark_of[tid] = float(np.median([belt.odometer(x[0]) - x[1] for x in views]))
                pending.append((d["decided"].get(tid, t + 0.3), tid))
        whole = any(not x[4] and not x[5] for x in obs)
        flow = flow_whole[0] if flow_whole else None
        measured = flow_whole[1] if len(flow_whole) > 1 else bool(samples and whole)
        if coarse and samples and not measured:  # cut only
            samples = [v for v in (belt.coarse_sample(t, s) for s in samples) if v is not None]
        belt.advance(t, samples)
        # As Camera.measure_belt (the same FlowScale): compared with whole views on one
        # frame in ten, counted in the tracks' units where no whole view measured the frame.
        scale = scales.setdefault(cam, FlowScale())
        if texture_flow != "off" and scale.wants(measured):
            v = scale.take(flow, samples if measured else [])
            if v is not None:
                belt.advance(t, [v])
        if (texture_flow == "every-frame" and measured and flow is not None
                and scale.ratio is not None):
            belt.advance(t, [flow * scale.ratio])
        for td, tid in [x for x in pending if x[0] <= t + 1e-9]:
            pending.remove((td, tid))
            ob = matched[tid]
            sched.add(tid, mark_of[tid], ob[2], ob[3])
        for c in sched.tick(t):
            jet = crossing(matched[c.track][1] + o.jet_cm)
            if jet is not None:
                mt = belt.measured_t if belt.measured_t is not None else t
                at_commit[c.track] = (c.on_s + valve + c.ms / 2000.0, jet, mt, belt.odometer(jet))
                at_commit[c.track] += (belt.odometer(mt),)
    stamps = np.unique([f[1] for f in d["frames"]])
    rows = []
    for tid, (arrival, jet, mt, odo_jet, odo_mt) in at_commit.items():
        ob = matched[tid]
        views = [x for x in d["finished"][tid][1] if not x[3]]
        offset = float(np.median([belt.odometer(x[0]) - world(x[0]) for x in views]))
        e = odo_jet - (mark_of[tid] + o.jet_cm)
        mark = offset - (mark_of[tid] - ob[1])
        extrap = (odo_jet - odo_mt) - (world(jet) - world(mt))
        v = float(speed[min(int(jet * o.fps), len(speed) - 1)])
        # The longest the loop went without a frame between the object's first view and its
        # crossing: a loaded machine's stall, through which nothing was measured.
        seen = stamps[(stamps >= d["finished"][tid][1][0][0]) & (stamps <= jet)]
        stall = float(np.diff(seen).max()) if len(seen) >= 2 else 0.0
        rows.append({"stall_s": stall, "track": tid, "err_ms": 1000.0 * (arrival - jet),
                     "mark_cm": mark,
                     "drift_cm": e - extrap - mark, "extrap_cm": extrap,
                     "mark_ms": 1000.0 * mark / max(v, 1.0), "jet_s": jet})
    return rows


def _q(a: list[float]) -> str:
    x = np.abs(np.asarray(a))
    return (f"p50 {np.median(x):.2f}, p90 {np.quantile(x, 0.9):.2f}, p99 "
            f"{np.quantile(x, 0.99):.2f}, max {x.max():.1f}")


def main() -> None:
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("out", type=Path)
    r.add_argument("--minutes", type=float, default=6.0)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--speed-changes", action="store_true")
    p = sub.add_parser("replay")
    p.add_argument("paths", type=Path, nargs="+")
    p.add_argument("--worst", type=int, default=0)
    p.add_argument("--texture-flow", default="without-whole-views",
                   choices=("without-whole-views", "every-frame", "off"),
                   help="where the belt's texture flow counts (recordings made since it hold "
                   "one in every frame): as the daemon has it, in every frame, or nowhere")
    p.add_argument("--raw-cut-samples", action="store_true",
                   help="cut blobs' samples at their value, as before BeltMotion.coarse_sample "
                   "(only for recordings made before it: later ones hold them weighed)")
    a = ap.parse_args()
    if a.cmd == "record":
        record(a.out, a.minutes, a.seed, a.speed_changes)
        return
    for path in a.paths:
        rows = replay(path, coarse=not a.raw_cut_samples, texture_flow=a.texture_flow)
        print(f"{path}: {len(rows)} objects planned")
        print(f"  plan error |ms|          {_q([x['err_ms'] for x in rows])}")
        print(f"  the mark alone |ms|      {_q([x['mark_ms'] for x in rows])}")
        calm = [x["err_ms"] for x in rows if x["stall_s"] <= STALL_S]
        if calm:
            print(f"  no stall > {STALL_S} s ({len(calm)}) {_q(calm)}")
        for k in ("mark_cm", "drift_cm", "extrap_cm"):
            x = np.asarray([row[k] for row in rows])
            print(f"  {k:10s} mean {x.mean():+.3f} sd {x.std():.3f} |p99| "
                  f"{np.quantile(np.abs(x), 0.99):.3f} cm")
        for row in sorted(rows, key=lambda x: -abs(x["err_ms"]))[:a.worst]:
            print(f"    track {row['track']:5d} at {row['jet_s']:7.2f} s: {row['err_ms']:+7.1f} ms"
                  f" (mark {row['mark_cm']:+.3f}, drift {row['drift_cm']:+.3f}, extrapolation "
                  f"{row['extrap_cm']:+.3f} cm)")


if __name__ == "__main__":
    main()
