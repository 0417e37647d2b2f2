"""knotlog.guard: the closed loop. A robot that asks a `knotlog train` model before it
moves (`--guard` on `simulate` and `record`), and the study of how many more knots that
ties (`knotlog guard-study`). The one layer that uses both the recorder (the robot, its
plans) and the analysis (features, model files); the program hands its opener to the
recorder's commands (ARCHITECTURE.md)."""
