# The task dispatcher's whole queue on /fleet/tasks (transient local, depth 1), published at every change:
# every open task in the order it will be served (queued ones by priority, then acceptance), then the
# ones assigned or under way, then the last finished ones (delivered, failed, canceled).
builtin_interfaces/Time stamp
TaskState[] tasks
uint32 delivered
uint32 failed
uint32 canceled
