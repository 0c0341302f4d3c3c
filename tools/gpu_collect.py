"""Packs what tools/gpu_perception.sh left in /root/pipe (or $PIPE_ROOT) into at most 8 files under $OUT:
the log, a tarball of every stage's metrics, configs and evaluations, and each stage's weights in float16
(``model.pt``, else ``last.pt`` of a run stopped early)."""

import os
import re
import subprocess
import tarfile
from pathlib import Path

from agcp_mj.perception.runtime import export_model

STAGES = ("pretrain", "coop_attention", "coop_max")


def main() -> None:
    root, out = Path(os.environ.get("PIPE_ROOT", "/root/pipe")), Path(os.environ["OUT"])
    log = (root / "log.txt").read_text(errors="replace") if (root / "log.txt").exists() else "(no log)"
    (out / "log.txt").write_text("\n".join(line for line in log.splitlines() if not re.search(r"Module .* took", line)))
    print(log[-4000:])
    with tarfile.open(out / "meta.tar.gz", "w:gz") as tar:
        for stage in STAGES:
            for name in ("metrics.jsonl", "config.json"):
                if (root / stage / name).exists():
                    tar.add(root / stage / name, arcname=f"{stage}/{name}")
        for p in [*root.glob("eval_*.json"), *(root / "export").glob("*.json")]:
            tar.add(p, arcname=p.relative_to(root).as_posix())
    for stage in STAGES:
        src = next((root / stage / n for n in ("model.pt", "last.pt") if (root / stage / n).exists()), None)
        if src is not None:
            dst = export_model(src, out / f"{stage}_{src.stem}_fp16.pt")
            print(f"[collect] {src} -> {dst.name} {dst.stat().st_size / 1e6:.2f} MB")
    folders = sorted(map(str, root.iterdir())) if root.exists() else []
    print(subprocess.run(["du", "-sh", *folders], capture_output=True, text=True).stdout)
    print(subprocess.run(["ls", "-la", str(out)], capture_output=True, text=True).stdout)


if __name__ == "__main__":
    main()
