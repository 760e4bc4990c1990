"""Writing a matplotlib figure: tight layout, the folder made, the figure closed."""

from __future__ import annotations

from pathlib import Path


def save(fig, path, dpi: int) -> Path:
    """Lay out ``fig``, write it to ``path`` (folders created) at ``dpi`` and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
