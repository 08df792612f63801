"""Studies built on scenes: the report, the stability battery, the demo, Beyond Monaghan."""
