"""The docked profile plot of the current cross section (matplotlib, true scale)."""

from __future__ import annotations

from matplotlib.backends.backend_qtagg import FigureCanvasQTAgg
from matplotlib.figure import Figure
from PySide6.QtCore import Signal
from PySide6.QtWidgets import QHBoxLayout, QLabel, QPushButton, QVBoxLayout, QWidget

from stelaevis.gui import services
from stelaevis.gui.models import Sections


class SectionPanel(QWidget):
    """Shows ``sections.current`` with the library's ``plot_profile``; exports SVG and CSV."""

    export_requested = Signal(str)    # "svg" or "csv"

    def __init__(self, sections: Sections, parent=None):
        super().__init__(parent)
        self.sections = sections
        v = QVBoxLayout(self)
        self.figure = Figure(figsize=(5, 3), layout="constrained")
        self.canvas = FigureCanvasQTAgg(self.figure)
        v.addWidget(self.canvas, 1)
        self.info = QLabel("Draw a section: Measure ▸ Section line, then click two points.")
        self.info.setWordWrap(True)
        v.addWidget(self.info)
        row = QHBoxLayout()
        self.svg_button = QPushButton("Export SVG…")
        self.csv_button = QPushButton("Export CSV…")
        for b in (self.svg_button, self.csv_button):
            b.setEnabled(False)
            row.addWidget(b)
        row.addStretch(1)
        v.addLayout(row)
        self.svg_button.clicked.connect(lambda: self.export_requested.emit("svg"))
        self.csv_button.clicked.connect(lambda: self.export_requested.emit("csv"))
        sections.subscribe(self._on_model)

    def _on_model(self, event, payload) -> None:
        self.refresh()

    def refresh(self) -> None:
        self.figure.clear()
        sec = self.sections.current
        has = sec is not None and sec.profile is not None
        self.svg_button.setEnabled(has)
        self.csv_button.setEnabled(has)
        if has:
            # side by side: the dock is wide and short; the profile keeps its true scale by
            # shrinking its box (not by widening the limits)
            axes = self.figure.subplots(1, 2, width_ratios=(3, 2)) \
                if self._has_relief(sec.profile) else self.figure.subplots(1, 1)
            services.plot_profile(sec.profile, axes)
            for ax in self.figure.axes[:1]:
                ax.set_adjustable("box")
            for ax in self.figure.axes:
                ax.title.set_fontsize(9)
            self.info.setText(self._describe(sec.profile))
        self.canvas.draw_idle()

    @staticmethod
    def _has_relief(profile) -> bool:
        return getattr(profile, "relief", None) is not None

    @staticmethod
    def _describe(profile) -> str:
        parts = []
        for attr, label in (("length", "length"), ("relief_range", "relief variation"),
                            ("depth", "max depth")):
            val = getattr(profile, attr, None)
            if isinstance(val, (int, float)):
                parts.append(f"{label} {val:.2f} mm")
        return ", ".join(parts) or "Profile at true scale (mm)."

    def data_axes(self):
        """The axes of the plot (for tests and exports)."""
        return self.figure.axes
