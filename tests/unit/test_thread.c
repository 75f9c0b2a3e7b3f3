/* common/thread.h: the name the kernel reports for the calling thread. */
#define _GNU_SOURCE /* syscall */
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cmocka.h>

#include "common/err.h"
#include "common/thread.h"

/* /proc/self/task/TID/comm of the calling thread, without the newline */
static void own_comm(char *out, size_t len)
{
    char path[64];
    snprintf(path, sizeof path, "/proc/self/task/%ld/comm", (long)syscall(SYS_gettid));
    FILE *f = fopen(path, "r");
    assert_non_null(f);
    assert_non_null(fgets(out, (int)len, f));
    fclose(f);
    out[strcspn(out, "\n")] = '\0';
}

typedef struct {
    const char *name;
    int rc;
    char comm[64];
} probe_t;

static void *named(void *arg)
{
    probe_t *p = arg;
    p->rc = thread_name(p->name);
    own_comm(p->comm, sizeof p->comm);
    return NULL;
}

static void run(probe_t *p)
{
    pthread_t t;
    assert_int_equal(pthread_create(&t, NULL, named, p), 0);
    assert_int_equal(pthread_join(t, NULL), 0);
}

static void test_names_the_calling_thread_only(void **state)
{
    (void)state;
    char before[64], after[64];
    own_comm(before, sizeof before);
    probe_t p = {.name = "td-probe"};
    run(&p);
    assert_int_equal(p.rc, 0);
    assert_string_equal(p.comm, "td-probe");
    own_comm(after, sizeof after);
    assert_string_equal(after, before); /* the creating thread keeps its name */
}

static void test_long_names_are_cut_to_15_bytes(void **state)
{
    (void)state;
    probe_t p = {.name = "td-a-name-longer-than-the-kernel-takes"};
    run(&p);
    assert_int_equal(p.rc, 0);
    assert_int_equal(strlen(p.comm), THREAD_NAME_MAX - 1);
    assert_memory_equal(p.comm, p.name, THREAD_NAME_MAX - 1);
}

static void test_refuses_empty_and_null(void **state)
{
    (void)state;
    assert_int_equal(thread_name(NULL), TD_EINVAL);
    assert_int_equal(thread_name(""), TD_EINVAL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_names_the_calling_thread_only),
        cmocka_unit_test(test_long_names_are_cut_to_15_bytes),
        cmocka_unit_test(test_refuses_empty_and_null),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
