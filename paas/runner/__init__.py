"""`paas up`: run the deployment described by compose.yaml as local processes (no containers).

* `compose` (pure): compose.yaml -> a process plan (argv, environment, replicas, start order, health,
  restart policy), with the container-only parts rewritten for one host (service endpoints to loopback
  ports, volume paths to host folders);
* `supervisor`: starts the plan, waits for health (liveliness tokens), restarts crashed services with
  back-off, streams logs with name prefixes and stops everything on Ctrl-C / SIGTERM;
* `cli`: the `paas up` sub-command.
"""
