"""The deployment every compose test expects: compose.yaml's services in their start order.

One list so that adding a service to compose.yaml means updating one expectation, not three.
"""

COMPOSE_START_ORDER = [
    "router",
    "planner",
    "recorder",
    "simulator",
    "prediction",
    "localization",
    "perception",
    "pipeline",
]
