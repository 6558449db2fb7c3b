"""mp4 previews of written sequences (Write's `preview` parameter), made with ffmpeg after a run."""
import os
import re
import shutil
import subprocess
import sys


def make_previews(graph, targets, frames, report):
    """Previews of the Write nodes that wrote something this run (or whose preview is missing)."""
    made = []
    for name in targets:
        node = graph.nodes.get(name)
        if node is None or node.type != "Write":
            continue
        preview = node.params.get("preview")
        pattern = node.params.get("path")
        if not preview or not isinstance(preview, str) or not isinstance(pattern, str):
            continue
        ffmpeg = shutil.which("ffmpeg")
        if not ffmpeg:
            print(f"swgraph: no ffmpeg on PATH: skipping preview {preview}", file=sys.stderr)
            continue
        dst = os.path.join(graph.base_dir, preview)
        if report["nodes"].get(name, {}).get("computed", 0) == 0 and os.path.exists(dst):
            continue
        src = os.path.join(graph.base_dir, re.sub(r"#+", lambda m: f"%0{len(m.group(0))}d", pattern))
        os.makedirs(os.path.dirname(dst) or ".", exist_ok=True)
        tmp = dst + ".tmp.mp4"
        cmd = [ffmpeg, "-v", "error", "-y", "-framerate", "24", "-start_number", str(min(frames))]
        if src.lower().endswith(".exr"):
            cmd += ["-apply_trc", "iec61966_2_1"]  # EXR is linear: encode for viewing
        # No B-frames: every frame decodes on its own, so viewers and Read can seek to any.
        cmd += ["-i", src, "-frames:v", str(max(frames) - min(frames) + 1), "-pix_fmt", "yuv420p", "-bf", "0",
                "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", tmp]
        result = subprocess.run(cmd, capture_output=True, text=True)
        if result.returncode != 0:
            print(f"swgraph: preview {preview} failed: {result.stderr.strip().splitlines()[-1:]}", file=sys.stderr)
            continue
        os.replace(tmp, dst)
        made.append(dst)
    return made
