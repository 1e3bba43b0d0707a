"""``MeshReader``: a VTK source algorithm that reads a mesh file with :func:`stelaevis.read`.

No maths here: the reader's ``RequestData`` calls the library reader (units, triangulation,
validation of the file) and shallow-copies the result into its output::

    reader = MeshReader()
    reader.SetFileName("stela.ply")
    reader.SetUnits("auto")
    mesh = run(reader)            # or reader >> AmbientOcclusionFilter() >> ...

``reader.Update()`` raises the reader's error (:class:`~stelaevis.MeshFileError`: the file,
the problem, the fix), and so does ``Update()`` of any stelaevis filter downstream.
"""

from __future__ import annotations

from stelaevis.filters._pipeline import StelaevisAlgorithm
from stelaevis.filters._vtk import vtkPolyData


class MeshReader(StelaevisAlgorithm):
    """Read PLY/OBJ/STL/OFF/VTK/VTP/VTU/glTF/GLB into vtkPolyData in mm."""

    def __init__(self):
        super().__init__(nInputPorts=0, nOutputPorts=1, outputType="vtkPolyData")
        self._file_name: str | None = None
        self._units = "auto"

    def SetFileName(self, name) -> None:  # noqa: N802 - VTK API
        """Set the mesh file to read (calls ``Modified()`` only on change)."""
        name = None if name is None else str(name)
        if name != self._file_name:
            self._file_name = name
            self.Modified()

    def GetFileName(self) -> str | None:  # noqa: N802 - VTK API
        """Return the mesh file name."""
        return self._file_name

    def SetUnits(self, units: str) -> None:  # noqa: N802 - VTK API
        """Set the unit of the file's coordinates (auto, mm, cm, m)."""
        units = str(units)
        if units != self._units:
            self._units = units
            self.Modified()

    def GetUnits(self) -> str:  # noqa: N802 - VTK API
        """Return the unit of the file's coordinates."""
        return self._units

    def _execute(self, inInfo, outInfo) -> None:  # noqa: N803 - VTK names
        from stelaevis._core.errors import MeshFileError
        from stelaevis.io.files import read

        if not self._file_name:
            raise MeshFileError("(no file)", "MeshReader has no file name",
                                "call SetFileName(path) first")
        mesh = read(self._file_name, units=self._units)
        vtkPolyData.GetData(outInfo).ShallowCopy(mesh)
