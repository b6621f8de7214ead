"""Logs and reports: the MCAP log contract, the metrics, and `selos-companion report`.

| module | what |
|---|---|
| `schemas` | the contract's topics and JSON Schemas (Foxglove opens them without plugins) |
| `messages` | each topic's message built from the project's records; the JSON encoding |
| `writer` | `LogWriter`: chunked, flushed every second of log time, crash-safe |
| `reader` | `read_log`: a log read back, whole or cut short |
| `rotation` | `RotatingLog`: a run's log as files closed by size and log time, the oldest deleted |
| `metrics` | the run metrics (ARCHITECTURE.md "Metrics"), one computation for every run |
| `report` | figures and metrics from companion, bridge or offline logs |

Shared with the simulator; the companion's own topics are `companion.run.runlog`'s.
"""
