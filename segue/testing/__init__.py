"""Reference implementations and test helpers: used by tests and benchmarks only, never by the runtime package."""
