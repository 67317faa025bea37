"""The trial runner: records, engines, persistence, safety and progress."""
