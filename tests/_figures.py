"""A figure as a reader sees it: no text box (titles, axis and tick labels, legends, notes,
colour-bar labels) overlapping another, measured with matplotlib's own window extents after
drawing (`text_overlaps`, `assert_readable`)."""

import itertools

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.text import Text


def _boxes(fig) -> list:
    """(name, Bbox) of every visible, non-empty text of `fig` and of every legend (as one
    box: its entries belong together)."""
    if fig.canvas is None or not hasattr(fig.canvas, "get_renderer"):
        FigureCanvasAgg(fig)
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    out = []

    def add(name, artist):
        if artist is None or not artist.get_visible():
            return
        if isinstance(artist, Text) and not artist.get_text().strip():
            return
        out.append((name, artist.get_window_extent(r)))

    legends = [ax.get_legend() for ax in fig.axes] + list(fig.legends)
    in_legend = {id(t) for lg in legends if lg is not None for t in lg.get_texts()}
    for i, ax in enumerate(fig.axes):
        tag = ax.get_title(loc="left") or ax.get_title() or f"axes {i}"
        for axis, labels, lim, k in ((ax.xaxis, ax.get_xticklabels(), ax.get_xlim(), 0),
                                     (ax.yaxis, ax.get_yticklabels(), ax.get_ylim(), 1)):
            if not axis.get_visible():  # e.g. a twin's hidden x axis
                continue
            lo, hi = min(lim), max(lim)
            for t in labels:  # only the ticks inside the view are drawn
                v = t.get_position()[k]
                if lo - 1e-9 * abs(hi - lo) <= v <= hi + 1e-9 * abs(hi - lo):
                    add(f"{tag}: {'xy'[k]}tick {t.get_text()!r}", t)
        add(f"{tag}: xlabel", ax.xaxis.label)
        add(f"{tag}: ylabel", ax.yaxis.label)
        for loc in ("left", "center", "right"):
            add(f"{tag}: title", ax._left_title if loc == "left" else ax.title if loc == "center" else ax._right_title)
        for t in ax.texts:
            if id(t) not in in_legend:
                add(f"{tag}: text {t.get_text()[:30]!r}", t)
        add(f"{tag}: legend", ax.get_legend())
    for t in fig.texts:  # the suptitle is one of them
        add(f"figure text {t.get_text()[:30]!r}", t)
    for lg in fig.legends:
        add("figure legend", lg)
    return out


def text_overlaps(fig, pad: float = 0.5) -> list[str]:
    """The pairs of text boxes of `fig` that overlap by more than `pad` pixels."""
    bad = []
    for (na, a), (nb, b) in itertools.combinations(_boxes(fig), 2):
        # an axes' own x and y tick labels touch only at its lower-left corner, by a few
        # pixels where both axes have a tick at the corner: matplotlib's layout, not a clash
        if na.split(": ")[0] == nb.split(": ")[0] and {na.split(": ")[1][:5], nb.split(": ")[1][:5]} == {"xtick", "ytick"}:
            continue
        w = min(a.x1, b.x1) - max(a.x0, b.x0)
        h = min(a.y1, b.y1) - max(a.y0, b.y0)
        if w > pad and h > pad:
            bad.append(f"{na} / {nb}")
    return bad


def assert_readable(fig):
    """Fail naming every overlapping pair of text boxes."""
    bad = text_overlaps(fig)
    assert not bad, "overlapping text: " + "; ".join(bad[:8])
