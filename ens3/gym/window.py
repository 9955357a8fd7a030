"""``render_mode="human"``: the frames of ``ens3/gym/render.py`` in a matplotlib window."""

from __future__ import annotations

from typing import Any

import numpy as np


def show(window: Any, frame: np.ndarray, fps: float) -> Any:
    """Draw ``frame`` in ``window`` (made on the first call); returns the window."""
    import matplotlib.pyplot as plt

    if window is None:
        fig, ax = plt.subplots(num="ens3")
        ax.set_axis_off()
        window = (fig, ax.imshow(frame))
        plt.show(block=False)
    else:
        window[1].set_data(frame)
    window[0].canvas.draw_idle()
    window[0].canvas.flush_events()
    plt.pause(1.0 / fps)
    return window


def close(window: Any) -> None:
    import matplotlib.pyplot as plt

    plt.close(window[0])
