"""Network pictures (ens3/analysis/netdraw.py): the layout of figs. 5/6, what each synapse looks like."""

from __future__ import annotations

from pathlib import Path

from matplotlib.colors import to_hex
from matplotlib.patches import FancyArrowPatch

from ens3.analysis.figure import save_figure
from ens3.analysis.netdraw import EXCITATORY, FROZEN, INHIBITORY, layout, network_figure
from ens3.common.network import Genome, Neuron, Synapse
from tests.analysis.images import assert_picture, assert_svg


def fig6_like() -> Genome:
    """16 inputs, outputs 16/17, hidden 18/19, super-critical self-loops, one frozen part."""
    syn = [(17, 17, 1.09), (16, 17, -1.0), (17, 16, 0.8), (18, 18, 1.2), (18, 19, 0.9),
           (19, 16, -0.9), (16, 18, -1.3), (2, 18, 0.7), (9, 19, -1.5), (12, 17, 1.1)]
    synapses = [Synapse(source=s, target=t, weight=w) for s, t, w in syn]
    synapses.append(Synapse(source=4, target=16, weight=0.4, frozen="all"))
    neurons = [Neuron(id=16), Neuron(id=17), Neuron(id=18, frozen="structure"), Neuron(id=19)]
    return Genome(inputs=16, outputs=2, neurons=neurons, synapses=synapses)


def arrows(genome: Genome, weights: bool = False) -> tuple[list[FancyArrowPatch], list[str]]:
    fig = network_figure(genome, weights)
    ax = fig.axes[0]
    drawn = [p for p in ax.patches if isinstance(p, FancyArrowPatch)
             and to_hex(p.get_edgecolor()) != FROZEN]
    return drawn, [t.get_text() for t in ax.texts]


def test_layout_rows_inputs_hidden_outputs() -> None:
    """Inputs in one row in id order at the bottom, outputs on top, hidden neurons between."""
    g = fig6_like()
    p = layout(g)
    assert [p[i].x for i in range(16)] == sorted(p[i].x for i in range(16))
    assert {p[i].y for i in range(16)} == {0.0}
    assert p[16].y == p[17].y > p[18].y > 0 and p[18].y == p[19].y
    assert p[16].x < p[17].x  # left motor drawn left


def test_every_synapse_drawn_in_its_sign_colour_width_by_weight() -> None:
    """One arrow per synapse (self-loops included); w>0 red, w<0 blue; wider for larger |w|."""
    g = fig6_like()
    drawn, _ = arrows(g)
    assert len(drawn) == len(g.synapses)
    colours = sorted(to_hex(a.get_edgecolor()) for a in drawn)
    positive = sum(s.weight > 0 for s in g.synapses)
    assert colours.count(EXCITATORY) == positive
    assert colours.count(INHIBITORY) == len(g.synapses) - positive
    widths = sorted((abs(s.weight), a.get_linewidth()) for s, a in zip(g.synapses, drawn,
                                                                       strict=True))
    assert [w for _, w in widths] == sorted(w for _, w in widths)


def test_weight_labels_only_when_asked() -> None:
    """--weights puts every weight on the picture (two decimals); without it none appear."""
    g = fig6_like()
    _, plain = arrows(g)
    _, labelled = arrows(g, weights=True)
    for s in g.synapses:
        assert f"{s.weight:.2f}" in labelled
    assert "1.09" not in plain
    assert {"left\nmotor", "right\nmotor"} <= set(plain)


def test_frozen_parts_are_shaded_and_in_the_legend() -> None:
    """A frozen neuron is filled grey; frozen synapses get a grey halo; the legend says so."""
    fig = network_figure(fig6_like())
    ax = fig.axes[0]
    halos = [p for p in ax.patches if isinstance(p, FancyArrowPatch)
             and to_hex(p.get_edgecolor()) == FROZEN]
    assert len(halos) == 1
    legend = ax.get_legend()
    assert legend is not None
    assert "frozen module part" in [t.get_text() for t in legend.get_texts()]


def test_png_and_svg_written(tmp_path: Path) -> None:
    """The figure is written as PNG of its size, not blank, in both colours; and as SVG."""
    fig = network_figure(fig6_like(), weights=True, title="fig. 6 style")
    save_figure(fig, tmp_path / "net.png")
    w, h = fig.get_size_inches()
    assert_picture(tmp_path / "net.png", (w, h), colours=(EXCITATORY, INHIBITORY))
    save_figure(network_figure(fig6_like()), tmp_path / "net.svg")
    assert_svg(tmp_path / "net.svg")


def test_empty_network_draws() -> None:
    """The initial empty network (no synapse) draws: neurons only, legend still there."""
    drawn, texts = arrows(Genome.empty(8, 2))
    assert drawn == [] and "9" in texts
