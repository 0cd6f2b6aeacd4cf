"""A real Rerun viewer's screenshot under a virtual X display: the viewer smoke test's
machinery, and how the README's figure (docs/viewer.png) is made:

    python tests/rerun_screenshot.py RUN.rrd docs/viewer.png

Needs Xvfb and a Vulkan driver (Debian: ``apt-get install xvfb mesa-vulkan-drivers``).
"""

from __future__ import annotations

import contextlib
import os
import select
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path


def rerun_executable() -> str | None:
    """The ``rerun`` CLI next to this interpreter (the venv's), else the one on PATH."""
    here = Path(sys.executable).parent / ("rerun.exe" if sys.platform == "win32" else "rerun")
    return str(here) if here.exists() else shutil.which("rerun")


def vulkan_icd_files() -> list[Path]:
    """Installed Vulkan driver manifests (e.g. Mesa's lavapipe from mesa-vulkan-drivers)."""
    if os.environ.get("VK_ICD_FILENAMES") or os.environ.get("VK_DRIVER_FILES"):
        names = (os.environ.get("VK_DRIVER_FILES") or os.environ["VK_ICD_FILENAMES"]).split(":")
        return [Path(n) for n in names if Path(n).exists()]
    dirs = ["/usr/share/vulkan/icd.d", "/usr/local/share/vulkan/icd.d", "/etc/vulkan/icd.d"]
    return sorted(f for d in dirs if Path(d).is_dir() for f in Path(d).glob("*.json"))


@contextlib.contextmanager
def virtual_display(size: str = "1920x1080x24", timeout_s: float = 10.0) -> Iterator[str]:
    """Run an Xvfb server for the duration; yield its DISPLAY (e.g. ``":3"``).

    ``-displayfd`` lets Xvfb pick a free display number, so parallel runs do not collide.
    """
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        raise FileNotFoundError("Xvfb is not installed (Debian/Ubuntu: apt-get install xvfb)")
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(
        [xvfb, "-displayfd", str(write_fd), "-screen", "0", size, "-nolisten", "tcp"],
        pass_fds=(write_fd,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write_fd)
    try:
        ready, _, _ = select.select([read_fd], [], [], timeout_s)
        number = os.read(read_fd, 64).decode().strip() if ready else ""
        if not number:
            raise RuntimeError(f"Xvfb did not report a display within {timeout_s} s")
        yield f":{number}"
    finally:
        os.close(read_fd)
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def screenshot(
    rrd_path: str | os.PathLike[str],
    png_path: str | os.PathLike[str],
    *,
    display: str | None = None,
    window_size: str = "1600x900",
    timeout_s: float = 120.0,
) -> Path:
    """Open ``rrd_path`` in the real viewer, save a screenshot to ``png_path`` and quit.

    Runs ``rerun RRD --screenshot-to PNG`` with the Vulkan backend (``WGPU_BACKEND=vulkan``;
    under Xvfb that is Mesa's software lavapipe), analytics off (``CI=1``), on a new port
    bound to localhost (``--new``: never hand the file to an already running viewer). The
    image has the window size in logical points times the viewer's pixel scale.
    """
    exe = rerun_executable()
    if exe is None:
        raise FileNotFoundError("the rerun CLI is not installed (pip install rerun-sdk)")
    png = Path(png_path)
    env = dict(os.environ, WGPU_BACKEND="vulkan", CI="1", RERUN_ANALYTICS="off")
    if display is not None:
        env["DISPLAY"] = display
        env.pop("WAYLAND_DISPLAY", None)
    with tempfile.TemporaryDirectory(prefix="rerun_runtime_") as runtime:
        env.setdefault("XDG_RUNTIME_DIR", runtime)  # winit/wgpu complain without one
        cmd = [
            exe,
            str(rrd_path),
            "--new",
            "--bind",
            "127.0.0.1",
            "--window-size",
            window_size,
            "--screenshot-to",
            str(png),
        ]
        proc = subprocess.run(
            cmd, env=env, capture_output=True, text=True, timeout=timeout_s, check=False
        )
    if proc.returncode != 0 or not png.exists():
        tail = "\n".join((proc.stdout + proc.stderr).splitlines()[-15:])
        raise RuntimeError(f"{' '.join(cmd)} failed (exit {proc.returncode}):\n{tail}")
    return png


if __name__ == "__main__":
    rrd, png = sys.argv[1:3]
    with virtual_display() as display:
        screenshot(rrd, png, display=display)
