"""The simulator's sensor models: what the agent may measure of the world (navigation sensors, LiDAR, camera).

Each module is pure (no Zenoh): it reads the World's true state and returns the sensor's message
structs from `schemas/`; the simulator's adapter publishes them on the session's keys.
"""
