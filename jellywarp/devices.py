"""Warp's devices as the command line meets them: a quiet start and a clear refusal of a device
this machine does not have (docs/design.md, "The house")."""

import warp as wp

from jellywarp.scene import SceneError


def quiet_warp() -> None:
    """No start-up banner or module-load lines (Warp 1.19 has config.quiet, 1.20 log_level)."""
    if hasattr(wp.config, "log_level"):
        wp.config.log_level = wp.LOG_WARNING
    else:
        wp.config.quiet = True


def check_device(name: str) -> None:
    """Initialise Warp quietly and refuse a device this machine does not have."""
    quiet_warp()
    wp.init()
    if name.startswith("cuda") and name not in [str(d) for d in wp.get_cuda_devices()] + (
            ["cuda"] if wp.is_cuda_available() else []):
        raise SceneError(f"--device {name}: no such CUDA device here (Warp sees: "
                         f"{', '.join(str(d) for d in wp.get_devices())})")
