"""The recorder: every bus message under a key expression into one MCAP file (`paas record`)."""
