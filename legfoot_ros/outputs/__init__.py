"""What ``legfoot process`` writes: the tables, the report, the lab's file formats, the rerun log."""
