r"""Pipeline updates that raise: a failure anywhere upstream comes out of ``Update()``.

VTK never raises from a pipeline update. Measured with VTK 9.7.2 (``tests/filters/test_errors.py``
holds these facts as tests):

* a failing algorithm emits ``ErrorEvent`` (message ``"ERROR: In <file>.cxx, line <n>\n<class>
  (0x…): <text>"``), its executive emits a second one (``"Algorithm <class> (0x…) returned failure
  for request: … Request: REQUEST_DATA"``), the algorithms downstream are not executed and
  ``Update()`` returns False; ``GetErrorCode()`` stays 0 (a missing ``.vtp``, a garbage ``.ply``);
  the executives have no ``GetLastPipelineRequestFailed``;
* VTK does not retry a failed request: the next ``Update()`` with nothing modified returns True and
  passes the failed algorithm's empty output downstream;
* an exception escaping a Python algorithm's ``RequestData`` (``KeyboardInterrupt`` and
  ``SystemExit`` included) becomes an ``ErrorEvent`` "Failure when calling method:
  ProcessRequest" and a failed request: the exception itself is lost (its traceback is printed on
  stderr only while no ``ErrorEvent`` observer is attached to that algorithm);
* ``a >> b`` builds a ``vtkmodules.util.execution_model.Pipeline`` whose ``update()`` calls
  ``last.update()``, which calls ``last.Update()`` through Python, so a Python ``Update`` override
  of the last algorithm is honoured; C++ callers (a plain VTK algorithm's ``Update()``) never see
  Python overrides.

So :func:`update` attaches an ``ErrorEvent`` observer to every algorithm upstream of the one it
updates (every input port, every connection) and to its executive, calls the C++ update, removes
the observers, and raises the first failure in the order VTK reported them: the recorded
exception of a stelaevis algorithm (:class:`StelaevisAlgorithm` records it in ``RequestData``), or
a :class:`StelaevisFilterError` naming a plain VTK algorithm and quoting its messages. Algorithms
that failed are ``Modified()``, so the next update re-executes them and fails (or succeeds) again
instead of passing an empty output on. ``StelaevisAlgorithm.Update()`` and
:func:`stelaevis.filters.run` both go through :func:`update`.
"""

from __future__ import annotations

import re
import traceback

from stelaevis._core.errors import StelaevisError
from stelaevis.filters._vtk import VTK_STRING, VTKPythonAlgorithmBase, vtkAlgorithm


class StelaevisFilterError(StelaevisError, RuntimeError):
    """An algorithm of a VTK pipeline failed during an update.

    Raised for a plain VTK algorithm that reported an error, and for an exception that is not a
    :class:`~stelaevis._core.errors.StelaevisError` inside a stelaevis filter (that exception is the
    ``__cause__``, so its traceback is printed). Errors stelaevis raises on purpose (e.g.
    :class:`~stelaevis.InvalidParameterError`) come out unchanged instead.

    Attributes
    ----------
    algorithm : vtkAlgorithm or None
        The first algorithm that failed.
    traceback : str or None
        The original Python traceback (stelaevis filter), or the VTK error text with its C++
        source location (plain VTK algorithm).
    vtk_messages : tuple of str
        Every VTK ``ErrorEvent`` message recorded during the update, in order.
    """

    def __init__(self, message: str, *, algorithm=None, traceback: str | None = None,
                 vtk_messages: tuple[str, ...] = ()):
        super().__init__(message)
        self.algorithm = algorithm
        self.traceback = traceback
        self.vtk_messages = tuple(vtk_messages)


class StelaevisAlgorithm(VTKPythonAlgorithmBase):
    """A VTK algorithm whose ``RequestData`` records its exception and whose ``Update()`` raises.

    Subclasses implement :meth:`_execute` (fill the outputs). ``RequestData`` catches
    ``Exception`` only: the exception is kept in ``last_error`` (traceback text in
    ``last_traceback``), the request fails, and ``Update()`` / ``UpdateWholeExtent()`` (hence
    ``(a >> b).update()``) and :func:`stelaevis.filters.run` raise it once the pipeline has
    returned. A ``KeyboardInterrupt`` or ``SystemExit`` is not a filter error: VTK's wrapping would
    swallow it, so it is kept apart and re-raised unchanged by the same calls.
    """

    def __init__(self, **kw):
        super().__init__(**kw)
        self.last_error: Exception | None = None
        self.last_traceback: str | None = None
        self._last_tb = None
        self._interrupt: BaseException | None = None

    def _execute(self, inInfo, outInfo) -> None:  # noqa: N803 - VTK names
        """Fill the outputs from the inputs (subclasses)."""
        raise NotImplementedError

    def RequestData(self, request, inInfo, outInfo):  # noqa: N802,N803 - VTK API
        self.last_error = self.last_traceback = self._last_tb = self._interrupt = None
        try:
            self._execute(inInfo, outInfo)
            return 1
        except Exception as exc:  # VTK cannot raise it: keep it for Update() / run()
            self.last_error = exc
            self._last_tb = exc.__traceback__
            self.last_traceback = traceback.format_exc()
            return 0
        except BaseException as exc:  # noqa: B036 - KeyboardInterrupt, SystemExit, ...
            # Not a filter error. Left to propagate, VTK 9.7's Python wrapping turns it into an
            # ErrorEvent and a failed request and drops it (measured: Ctrl-C in a long filter
            # would just yield an empty output); kept here, Update() / run() re-raise it as is.
            self._interrupt = exc
            return 0

    def Update(self, *args):  # noqa: N802 - VTK API
        """Bring the outputs up to date (``vtkAlgorithm.Update`` arguments); raise on failure.

        Returns
        -------
        bool or int
            What ``vtkAlgorithm.Update`` returns (True on success).

        Raises
        ------
        StelaevisError
            The error of the first algorithm upstream that failed (see :func:`update`).
        """
        return update(self, *args)

    def UpdateWholeExtent(self):  # noqa: N802 - VTK API
        """``vtkAlgorithm.UpdateWholeExtent``, raising like :meth:`Update`."""
        return update(self, method="UpdateWholeExtent")


def upstream(algorithm) -> list:
    """``algorithm`` and every algorithm upstream of it, breadth first.

    Follows every input port and every connection of each port (repeatable inputs such as
    ``vtkAppendPolyData``'s, second ports such as ``vtkProbeFilter``'s source).
    """
    order, seen, queue = [], set(), [algorithm]
    while queue:
        alg = queue.pop(0)
        if id(alg) in seen:  # the list keeps every wrapper alive: ids are not reused
            continue
        seen.add(id(alg))
        order.append(alg)
        for port in range(alg.GetNumberOfInputPorts()):
            for k in range(alg.GetNumberOfInputConnections(port)):
                conn = alg.GetInputConnection(port, k)
                producer = None if conn is None else conn.GetProducer()
                if producer is not None:
                    queue.append(producer)
    return order


def update(algorithm, *args, method: str = "Update"):
    """Call the C++ ``vtkAlgorithm.<method>(*args)`` of ``algorithm``; raise the first failure.

    Parameters
    ----------
    algorithm : vtkAlgorithm
        Any algorithm (stelaevis or plain VTK) at the end of the pipeline to update.
    *args
        Passed to the method (e.g. an output port for ``Update``).
    method : str
        ``"Update"`` or ``"UpdateWholeExtent"``.

    Returns
    -------
    bool or int
        The method's result.

    Raises
    ------
    KeyboardInterrupt, SystemExit
        Unchanged, when one interrupted a stelaevis algorithm's ``RequestData``.
    StelaevisError
        The recorded error of the first stelaevis algorithm that failed, unchanged (traceback
        down to the line that raised, and a note naming the filter).
    StelaevisFilterError
        A plain VTK algorithm reported an error (the message names it and quotes VTK), or a
        stelaevis algorithm failed with an exception that is not a ``StelaevisError`` (its
        ``__cause__``).
    """
    graph = upstream(algorithm)
    events: list[tuple[object, bool, str]] = []
    tags = []
    try:
        for alg in graph:
            if not _hides_traceback(alg):
                tags.append((alg, alg.AddObserver("ErrorEvent", _recorder(events, alg, True))))
            ex = alg.GetExecutive()
            tags.append((ex, ex.AddObserver("ErrorEvent", _recorder(events, alg, False))))
        result = getattr(vtkAlgorithm, method)(algorithm, *args)  # C++: no Python override
    finally:
        for obj, tag in tags:
            obj.RemoveObserver(tag)
    _raise_failure(algorithm, graph, events, bool(result))
    return result


# ---------------------------------------------------------------------------------- internals
def _hides_traceback(alg) -> bool:
    # a Python algorithm that is not ours: VTK prints the traceback of its exception on stderr
    # only while no ErrorEvent observer is attached to it, so observe its executive only
    return isinstance(alg, VTKPythonAlgorithmBase) and not isinstance(alg, StelaevisAlgorithm)


def _recorder(events: list, alg, own: bool):
    def on_error(_caller, _event, message=None):
        events.append((alg, own, "" if message is None else str(message)))

    on_error.CallDataType = VTK_STRING  # the message arrives as the call data
    return on_error


def _name(alg) -> str:
    name = type(alg).__name__
    label = alg.GetObjectName() if hasattr(alg, "GetObjectName") else ""
    if label:
        name += f" {label!r}"
    return name


_VTK_ERROR = re.compile(r"^\s*ERROR: In (?P<file>.*?), line (?P<line>\d+)\s*\n"
                        r"\S+ \(0x[0-9a-fA-F]+\): (?P<text>.*)$", re.S)
_REQUEST = re.compile(r"Request: (REQUEST_\w+)")


def _clean(message: str) -> str:
    """``'Error opening file x [vtkXMLReader.cxx, line 371]'`` from VTK's message."""
    m = _VTK_ERROR.match(message)
    if m is None:
        return " ".join(message.split())
    return f"{' '.join(m['text'].split())} [{m['file']}, line {m['line']}]"


def _note_once(exc: BaseException, note: str) -> None:
    if note not in getattr(exc, "__notes__", ()):
        exc.add_note(note)


def _raise_failure(target, graph: list, events: list, ok: bool) -> None:
    for alg in graph:
        interrupt = getattr(alg, "_interrupt", None)
        if interrupt is not None:
            alg._interrupt = None
            alg.Modified()
            raise interrupt
    failed: list = []
    for alg, _, _ in events:
        if not any(alg is f for f in failed):
            failed.append(alg)
    for alg in graph:  # failures of an earlier update that VTK does not retry
        if getattr(alg, "last_error", None) is not None and not any(alg is f for f in failed):
            failed.append(alg)
    if not failed:
        if ok:
            return
        raise StelaevisFilterError(f"{_name(target)}: the VTK pipeline update failed without "
                                   "an error message", algorithm=target)
    for alg in failed:
        alg.Modified()  # VTK does not retry a failed request: make the next update re-execute
    first = failed[0]
    where = "" if first is target else f" (updating {_name(target)})"
    messages = tuple(m for _, _, m in events)
    also = [_name(a) for a in failed[1:]]
    exc = getattr(first, "last_error", None)
    if exc is not None:
        note = f"raised in {_name(first)}.RequestData{where}"
        if isinstance(exc, StelaevisError):
            _note_once(exc, note)
            if also:
                _note_once(exc, "also failed: " + ", ".join(also))
            raise exc.with_traceback(first._last_tb)
        err = StelaevisFilterError(f"{_name(first)} failed{where}: {type(exc).__name__}: {exc}",
                                   algorithm=first, traceback=first.last_traceback,
                                   vtk_messages=messages)
        if also:
            err.add_note("also failed: " + ", ".join(also))
        raise err from exc.with_traceback(first._last_tb)
    own = [m for a, o, m in events if a is first and o]
    execs = [m for a, o, m in events if a is first and not o]
    requests = [r for m in execs for r in _REQUEST.findall(m)]
    text = "; ".join(_clean(m) for m in own)
    if not text:
        text = ("the request failed (a Python algorithm: VTK printed its traceback on stderr)"
                if _hides_traceback(first) else "the request failed")
    in_request = f" in {requests[0]}" if requests else ""
    err = StelaevisFilterError(f"{_name(first)} failed{in_request}{where}: {text}",
                               algorithm=first,
                               traceback="\n".join(m.strip() for m in own + execs) or None,
                               vtk_messages=messages)
    for m in own:
        err.add_note(m.strip())
    if also:
        err.add_note("also failed: " + ", ".join(also))
    raise err
