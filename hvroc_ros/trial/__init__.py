"""What every node shares about a trial."""
