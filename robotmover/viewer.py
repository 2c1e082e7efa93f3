"""Live viewers for ``robotmover play --viewer``: Rerun (remote-friendly) and Newton's ViewerGL (a display).

Both are Newton's own viewers fed the environment's Newton model and state, with the two
Interaction Chains drawn as line batches (``chains/human`` red, ``chains/robot`` blue):

- ``rerun`` (:class:`newton.viewer.ViewerRerun`, needs ``rerun-sdk``: ``pip install
  'robotmover[viewer]'``). With ``rrd`` the recording goes to a ``.rrd`` file only (open it anywhere
  with ``rerun file.rrd``): the way to watch a run on a remote GPU machine. Without it a gRPC
  server and a web viewer are served on this machine (ports 9876 and 9090); over SSH forward both
  (``ssh -L 9090:localhost:9090 -L 9876:localhost:9876 host``) and open http://localhost:9090.
  ``address`` streams to a Rerun viewer that is already running (``rerun`` on your laptop,
  reached through ``ssh -R 9876:localhost:9876 host``: ``rerun+http://127.0.0.1:9876/proxy``).
- ``gl`` (:class:`newton.viewer.ViewerGL`, needs ``pyglet``: ``pip install 'newton[examples]'``)
  opens a window; it needs a local display (X forwarding works but is slow).
"""

from __future__ import annotations

import pathlib

import numpy as np

__all__ = ["VIEWERS", "LiveViewer", "viewer_available"]

VIEWERS = ("rerun", "gl")
"""Live viewer kinds ``robotmover play --viewer`` accepts."""

_NEEDS = {"rerun": ("rerun", "rerun-sdk (pip install 'robotmover[viewer]')"),
          "gl": ("pyglet", "pyglet (pip install 'newton[examples]') and a display")}


def viewer_available(kind: str) -> tuple[bool, str]:
    """Whether viewer ``kind`` can start here: ``(True, "")`` or ``(False, what is missing)``."""
    import importlib.util

    if kind not in VIEWERS:
        return False, f"unknown viewer {kind!r}; choose one of {', '.join(VIEWERS)}"
    module, what = _NEEDS[kind]
    if importlib.util.find_spec(module) is None:
        return False, f"the {kind} viewer needs {what}"
    return True, ""


class LiveViewer:
    """A Newton viewer fed by :func:`robotmover.train.play.play` every control step.

    Args:
        kind: ``"rerun"`` or ``"gl"``.
        rrd: Rerun only: record to this ``.rrd`` file instead of serving a viewer.
        address: Rerun only: stream to a running viewer at this gRPC address.
        web_port, grpc_port: Rerun only: ports of the served web viewer and gRPC server.
    """

    def __init__(self, kind: str, *, rrd=None, address: str | None = None, web_port: int = 9090,
                 grpc_port: int = 9876):
        ok, why = viewer_available(kind)
        if not ok:
            raise RuntimeError(why)
        if rrd is not None and kind != "rerun":
            raise ValueError("an .rrd recording needs the rerun viewer")
        self.kind = kind
        self.rrd = pathlib.Path(rrd) if rrd is not None else None
        self.address = address
        self.web_port, self.grpc_port = web_port, grpc_port
        self.viewer = None
        self.show_reference = True
        self.url: str | None = None

    def start(self, env, *, show_reference: bool = True) -> None:
        import newton.viewer

        self.show_reference = show_reference
        if self.kind == "rerun":
            if self.rrd is not None:
                self.rrd.parent.mkdir(parents=True, exist_ok=True)
                self.viewer = _rerun_file_viewer(str(self.rrd))
            else:
                self.viewer = newton.viewer.ViewerRerun(
                    app_id="robotmover", address=self.address, serve_web_viewer=self.address is None,
                    web_port=self.web_port, grpc_port=self.grpc_port, keep_historical_data=True)
                if self.address is None:
                    self.url = f"http://localhost:{self.web_port}"
        else:
            self.viewer = newton.viewer.ViewerGL()
        self.viewer.set_model(env.model)

    def log(self, env, t: float) -> None:
        import warp as wp

        v = self.viewer
        v.begin_frame(t)
        v.log_state(env.state0)
        W = env.num_envs
        nodes_all = env.chain.chains.nodes.numpy()  # [W, robots, nodes, 3]
        count_all = env.chain.chains.node_count.numpy()
        dev = env.wp_device

        def lines(name, s, e, color):
            if s:
                v.log_lines(name, wp.array(np.concatenate(s), dtype=wp.vec3, device=dev),
                            wp.array(np.concatenate(e), dtype=wp.vec3, device=dev), color)
            else:
                v.log_lines(name, None, None, color, hidden=True)

        for k in range(nodes_all.shape[1]):  # every robot of a world (two when they collaborate)
            robot, count = nodes_all[:, k], count_all[:, k]
            starts, ends = [], []
            for w in range(W):
                n = int(count[w])
                if n >= 2:
                    starts.append(robot[w, :n - 1])
                    ends.append(robot[w, 1:n])
            lines("chains/robot" if k == 0 else f"chains/robot_{k}", starts, ends,
                  ((0.10, 0.40, 0.95), (0.10, 0.75, 0.25))[k % 2])
        if self.show_reference:
            human = env.reference.frame.nodes.numpy()
            if nodes_all.shape[1] == 1:  # two robots imitate the arms' chains, not the bank's
                lines("chains/human", [human[w, :-1] for w in range(W)], [human[w, 1:] for w in range(W)],
                      (0.90, 0.10, 0.10))
            if getattr(env, "two_arm", False):
                ep = env.episode.ep
                arms = env._reference_arm_nodes(ep.clip.numpy(), ep.frame.numpy())
                for k, (arm, color) in enumerate(zip(("left", "right"), ((0.95, 0.50, 0.40), (0.60, 0.05, 0.30)))):
                    lines(f"chains/human_{arm}", [arms[w, k, :-1] for w in range(W)],
                          [arms[w, k, 1:] for w in range(W)], color)
        v.end_frame()

    def close(self) -> pathlib.Path | None:
        import sys

        if self.url is not None and sys.stdin.isatty():  # the served recording lives as long as this process
            input(f"serving the recording at {self.url}; press Enter to stop ")
        if self.viewer is not None:
            if self.kind == "rerun":
                import rerun as rr

                rr.disconnect()
            else:
                self.viewer.close()
            self.viewer = None
        return self.rrd


def _rerun_file_viewer(path: str):
    """Newton's ViewerRerun recording to ``path`` only, serving and spawning nothing.

    ViewerRerun connects to, serves or spawns a viewer unless it believes it runs in a notebook
    (where it leaves that to ``show_notebook``); with that belief and ``record_to_rrd`` the
    recording goes to the file alone.
    """
    from unittest import mock

    import newton.viewer

    with mock.patch.dict(newton.viewer.ViewerRerun.__init__.__globals__, {"is_jupyter_notebook": lambda: True}):
        viewer = newton.viewer.ViewerRerun(app_id="robotmover", record_to_rrd=path, keep_historical_data=True)
    viewer.is_jupyter_notebook = False
    return viewer
