"""MCAP logs for Foxglove: written with the mcap library (`writer`), read and recovered with it.

Modules: `run_logger` (the log of a run), `optional` (a log only when `log.mcap` asks),
`writer` (blocks of records), `encode` and `wire`
(per-frame payloads), `scene` (the 3D scene from the MuJoCo model), `messages` (schemas),
`metadata`, `signals`, `resume` (continuing a log), `read` (tolerant reading), `info`
(`log info`), `recover` (`log recover`).
"""
