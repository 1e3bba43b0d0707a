"""The stelaevis desktop app (PySide6 + pyvistaqt). The only package that imports Qt."""
