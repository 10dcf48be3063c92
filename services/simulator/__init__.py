"""Simulator service: the CARLA stand-in that runs sessions and scores drives."""
