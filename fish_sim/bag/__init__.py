"""Bag recording, playback and crash recovery on rosbag2 directories, written with `rosbags`."""
