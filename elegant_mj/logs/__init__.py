"""MCAP logs for Foxglove: written by foxglove-sdk, read and recovered with the mcap library.

Modules: `run_logger` (the writer of a run), `encode` and `wire` (per-frame payloads), `scene`
(the 3D scene from the MuJoCo model), `messages` (schemas), `metadata`, `signals`, `resume`
(continuing a log), `read` (tolerant reading), `info` (`log info`), `recover` (`log recover`).
"""
