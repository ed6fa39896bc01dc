"""Safe storage: files a user may receive from someone else, read without unpickling (weights and plain data only)."""
