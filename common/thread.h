/* Thread names, so that `top -H`, `ps -L`, gdb and /proc/PID/task/TID/comm
 * tell the daemon's threads apart (bench/cm.sh reads the monitor thread's
 * CPU time by its name). Names are the "td-" convention of daemon/: td-engine,
 * td-writer, td-watch, td-builder, td-udp, td-mqtt, td-cmdout, td-sse. */
#ifndef TORSION_THREAD_H
#define TORSION_THREAD_H

#define THREAD_NAME_MAX 16 /* the kernel's TASK_COMM_LEN, with the NUL */

/* Names the calling thread: the first THREAD_NAME_MAX - 1 bytes of name
 * (longer names are cut, as the kernel would refuse them). 0, or a negative
 * td_err code (TD_EINVAL: NULL or empty name; TD_EIO: the kernel refused).
 * Costs a system call: call it once at a thread's start, never in a loop. */
int thread_name(const char *name);

#endif
