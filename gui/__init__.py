"""The stelaevis desktop app (PySide6 + pyvistaqt). The only package that imports Qt.

``QT_API`` is set to ``pyside6`` here, before any module of the package can import pyvistaqt
(qtpy would otherwise pick whichever Qt binding it finds first).
"""

import os as _os

_os.environ["QT_API"] = "pyside6"
