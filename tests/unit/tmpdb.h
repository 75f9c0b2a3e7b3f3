/* The database files of the unit tests: a fresh mkstemp name under /tmp, and
 * the removal of the file with what SQLite and the store keep beside it (the
 * WAL, the shared-memory index, the single-writer lock). Header-only, as each
 * test is one .c file linked with the library. */
#ifndef TORSION_TEST_TMPDB_H
#define TORSION_TEST_TMPDB_H

#include <stdio.h>
#include <unistd.h>

/* Creates an empty file named /tmp/NAME_ and six characters mkstemp picks
 * (the template's X's), and writes that name into path[len]; 0, or -1 when
 * the name does not fit or mkstemp fails. */
static inline int tmpdb_make(char *path, size_t len, const char *name)
{
    int n = snprintf(path, len, "/tmp/%s_XXXXXX", name);
    if (n < 0 || (size_t)n >= len)
        return -1;
    int fd = mkstemp(path);
    if (fd < 0)
        return -1;
    close(fd);
    return 0;
}

/* Removes path and its -wal, -shm and .lock files (those missing are fine). */
static inline void tmpdb_remove(const char *path)
{
    const char *ext[] = {"", "-wal", "-shm", ".lock"};
    for (int i = 0; i < 4; i++) {
        char p[4096];
        snprintf(p, sizeof p, "%s%s", path, ext[i]);
        unlink(p);
    }
}

#endif
