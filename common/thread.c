/* common/thread.h: pthread_setname_np on the calling thread. */
#define _GNU_SOURCE /* pthread_setname_np */
#include "common/thread.h"

#include <pthread.h>
#include <string.h>

#include "common/err.h"

int thread_name(const char *name)
{
    if (!name || !name[0])
        return TD_EINVAL;
    char cut[THREAD_NAME_MAX];
    size_t n = strlen(name);
    if (n > THREAD_NAME_MAX - 1)
        n = THREAD_NAME_MAX - 1;
    memcpy(cut, name, n);
    cut[n] = '\0';
    return pthread_setname_np(pthread_self(), cut) ? TD_EIO : 0;
}
