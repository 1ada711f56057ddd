"""Our rosbag2 (MCAP) recordings: writing, reading, checking and recovering them; the message
definitions they carry."""
