"""Studies: sequences of steady solves behind the ``gasgrain figure`` commands.

A study takes a validated :class:`~gasgrain.scenes.spec.Scene`, runs its solves (warm-started
continuation where it helps), and returns plain numpy results with a ``summary()`` for
``summary.json``, a CSV writer and a plot function. The CLI layer (:mod:`gasgrain.cli.figure`)
only validates the user's input, stages the outputs and prints.

- :mod:`gasgrain.studies.fig2` — P1 Fig. 2: depth-averaged sqrt(T)/dU against r/d in the 2D
  cell for Stokes numbers from dry to viscous-dominated, with the gas–solid slip analysis.
"""

from .fig2 import (
    DEFAULT_STOKES as DEFAULT_STOKES,
    SLIP_THRESHOLD as SLIP_THRESHOLD,
    Fig2Case as Fig2Case,
    Fig2Result as Fig2Result,
    SlipAnalysis as SlipAnalysis,
    check_scene as check_scene,
    check_stokes as check_stokes,
    fig2_study as fig2_study,
    plot_fig2 as plot_fig2,
    slip_analysis as slip_analysis,
    write_csv as write_csv,
)


__all__ = [
    "DEFAULT_STOKES", "SLIP_THRESHOLD", "Fig2Case", "Fig2Result", "SlipAnalysis", "check_scene",
    "check_stokes", "fig2_study", "plot_fig2", "slip_analysis", "write_csv",
]
