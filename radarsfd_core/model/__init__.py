"""The model, as diffusers lays one out: networks (models/), noise schedules (schedulers), losses, pipelines."""
