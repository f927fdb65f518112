"""`mbptt render CHECKPOINT --out FILE`: an offscreen video of a trained organism or bicycle."""

from __future__ import annotations

import argparse

from mbptt_mjx.cli import CLIError
from mbptt_mjx.commands import common


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "render", help="offscreen video of a trained agent (mp4 or GIF)", formatter_class=common.HelpFormatter,
        description="Roll out a trained organism or bicycle checkpoint (analytic or MJX body: an MJX bicycle is "
                    "drawn as its own simulated MJCF model) with the training rollout core and write a video "
                    "(mp4, or a GIF when FILE ends in .gif). Headless: EGL, else OSMesa (MUJOCO_GL=egl|osmesa "
                    "picks one). stdout: the written paths only (--json: one object).")
    p.add_argument("checkpoint", help="checkpoint file, or run folder (its newest intact checkpoint)")
    p.add_argument("--out", required=True, metavar="FILE", help="video file to write (.mp4, or .gif)")
    p.add_argument("--episodes", type=common.episodes_type(100), default=4,
                   help="episodes to show (at most 100: every frame is held in memory)")
    p.add_argument("--seed", type=common.seed, default=0, help="seed of the episodes drawn")
    p.add_argument("--seed-index", type=common.nonneg_int,
                   help="which of the checkpoint's trained seeds acts (default: the best final validation)")
    p.add_argument("--camera", help="scene camera (organism: oblique (default), top, follow; "
                                    "bicycle: follow (default), overview)")
    p.add_argument("--width", type=common.positive_int, default=640, help="video width in pixels (all tiles)")
    p.add_argument("--height", type=common.positive_int, default=480, help="video height in pixels (all tiles)")
    p.add_argument("--fps", type=common.positive_float,
                   help="frames per second (organism: 15; bicycle: 25, a ride plays in real time)")
    p.add_argument("--frames-per-step", type=common.positive_int, default=2,
                   help="organism: frames per control step (positions interpolated between steps)")
    p.add_argument("--hold", type=common.nonneg_int, default=0, help="repeat the last frame this many more times")
    p.add_argument("--layout", choices=("grid", "sequence"), default="grid", metavar="{grid,sequence}",
                   help="grid: the episodes side by side; sequence: one after another")
    p.add_argument("--poster", metavar="PNG", help="also write the last frame as this PNG")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (video, poster, frames, fps, episodes) on stdout")
    p.set_defaults(func=cmd_render)


def rebuild(meta: dict):
    """The Train of an organism or bicycle run (each command's own rebuild)."""
    from mbptt_mjx.commands import bicycle, organism

    kind = meta.get("experiment")
    if kind == "organism":
        return organism.rebuild(meta)
    if kind == "bicycle":
        return bicycle.rebuild(meta)
    raise CLIError(f"this checkpoint is a {kind!r} run; `mbptt render` draws organism and bicycle runs")


def best_seed_index(meta: dict) -> int:
    final = (meta.get("history") or {}).get("validation_reward") or []
    return int(max(range(len(final[-1])), key=lambda i: final[-1][i])) if final and final[-1] else 0


def experiment_of(path: str) -> str | None:
    """The experiment a checkpoint (file or run folder) was trained for; None if it cannot be read
    (load_checkpoint then says why)."""
    from mbptt_mjx import checkpoint as ckpt

    try:
        return ckpt.load_meta(ckpt.resolve(path)).get("experiment")
    except ckpt.CheckpointError:
        return None


def cmd_render(args: argparse.Namespace) -> int:
    from mbptt_mjx.render import bicycle as bike_render
    from mbptt_mjx.render import gl, video
    from mbptt_mjx.render import organism as org_render

    kind = experiment_of(args.checkpoint)
    lib = bike_render if kind == "bicycle" else org_render
    camera = args.camera or lib.CAMERAS[0]
    if camera not in lib.CAMERAS:  # before anything slow
        raise CLIError(f"unknown camera {camera!r}; the {kind or 'organism'} scene has {', '.join(lib.CAMERAS)}")
    try:
        video.check_writable(args.out)
        if args.poster:
            video.check_writable(args.poster)
        gl.select_backend()
    except (gl.GLError, video.VideoError) as e:
        raise CLIError(str(e)) from None
    train, ts, meta = common.load_checkpoint(args.checkpoint, rebuild)
    from mbptt_mjx.learn.train import unstack

    n_seeds = len(meta["seeds"])
    idx = best_seed_index(meta) if args.seed_index is None else args.seed_index
    if idx >= n_seeds:
        raise CLIError(f"--seed-index {idx}: the checkpoint holds {n_seeds} seed(s) (0 .. {n_seeds - 1})")
    common.log(f"rendering {args.episodes} episode(s) of seed index {idx} (iteration {meta.get('iteration')}), "
               f"{gl.select_backend()} -> {args.out}")
    options = dict(episodes=args.episodes, seed=args.seed, camera=camera, width=args.width, height=args.height,
                   layout=args.layout, poster=args.poster, hold=args.hold, progress=not args.no_progress)
    if args.fps is not None:
        options["fps"] = args.fps
    if lib is org_render:
        options["frames_per_step"] = args.frames_per_step
    try:
        result = lib.write_video(train, unstack(ts.params, idx), args.out, **options)
    except (ValueError, gl.GLError, video.VideoError) as e:
        raise CLIError(str(e)) from None
    if args.json:
        common.emit_json(result)
    else:
        print(result["video"])
        if result["poster"]:
            print(result["poster"])
    return 0
