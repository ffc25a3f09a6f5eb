"""Input / output: ROS bags (read and write), message payloads, datasets on disk."""
