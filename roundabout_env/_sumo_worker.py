"""The helper process of :class:`~roundabout_env.sumo_adapter.ProcessSimulation`.

Run as ``python -m roundabout_env._sumo_worker FD``; nothing else starts it. It holds one
in-process libsumo simulation at a time and answers the calls of its parent over a socket
pair (:mod:`multiprocessing.connection` framing, pickled messages):

- ``(op, args, kwargs, True)``: run ``op`` and send back ``("ok", result)`` or
  ``("err", exception)``;
- ``(op, args, kwargs, False)``: run ``op`` and send nothing (``set_speed``: the parent
  does not wait for it); an error it raises is sent with the reply to the next call.

``step`` answers with the states and the colliding vehicles of that step, so one SUMO step
is one round trip. The process ends when its parent says ``quit`` or closes the pipe
(the parent died), closing SUMO first, so SUMO prints nothing at exit.
"""

from __future__ import annotations

import pickle
import sys
from multiprocessing.connection import Connection
from typing import Any


def _picklable(exc: BaseException) -> BaseException:
    """``exc`` if it survives pickling, else a RuntimeError with its type and message."""
    try:
        pickle.loads(pickle.dumps(exc))
    except Exception:
        return RuntimeError(f"{type(exc).__name__}: {exc}")
    return exc


def serve(conn: Connection) -> None:
    """Answer ``conn``'s calls until it says ``quit`` or closes."""
    from roundabout_env.sumo_adapter import SumoSimulation

    sim: SumoSimulation | None = None
    deferred: BaseException | None = None
    try:
        while True:
            try:
                op, args, kwargs, reply = conn.recv()
            except (EOFError, OSError):
                return
            if op == "quit":
                return
            result: Any = None
            error: BaseException | None = None
            try:
                if op == "start":
                    if sim is not None:
                        sim.close()
                    sim = SumoSimulation(args[0])
                    sim.start(seed=args[1])
                elif op == "close":
                    if sim is not None:
                        sim.close()
                    sim = None
                elif sim is None:
                    raise RuntimeError(f"{op}() before start() in the SUMO helper process")
                elif op == "step":
                    states = sim.step()
                    result = (states, sim.colliding_vehicles())
                elif op == "time":
                    result = sim.time
                else:
                    result = getattr(sim, op)(*args, **kwargs)
            except BaseException as exc:  # every error goes back to the caller
                error = _picklable(exc)
            if not reply:
                deferred = deferred or error
                continue
            if deferred is not None:
                error, deferred = deferred, None
            conn.send(("err", error) if error is not None else ("ok", result))
    finally:
        if sim is not None:
            sim.close()


def main(argv: list[str]) -> None:
    """Entry point: ``argv[0]`` is this end's file descriptor of the socket pair."""
    serve(Connection(int(argv[0])))


if __name__ == "__main__":
    main(sys.argv[1:])
