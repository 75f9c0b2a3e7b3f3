/* The dashboard's static files under static_dir: no dot segments, no
 * hidden files, no links out of the directory, a known content type. */
#include "api/internal.h"

#include <fcntl.h>
#include <limits.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

static const struct {
    const char *ext, *type;
} mime[] = {
    {".html", "text/html; charset=utf-8"},
    {".js", "text/javascript; charset=utf-8"},
    {".mjs", "text/javascript; charset=utf-8"},
    {".css", "text/css; charset=utf-8"},
    {".svg", "image/svg+xml"},
    {".png", "image/png"},
    {".json", "application/json"},
    {".map", "application/json"},
    {".ico", "image/x-icon"},
    {".txt", "text/plain; charset=utf-8"},
    {".woff2", "font/woff2"},
};

static const char *mime_of(const char *path)
{
    const char *slash = strrchr(path, '/');
    const char *dot = strrchr(slash ? slash : path, '.');
    if (!dot)
        return NULL;
    for (size_t i = 0; i < sizeof mime / sizeof mime[0]; i++)
        if (strcasecmp(dot, mime[i].ext) == 0)
            return mime[i].type;
    return NULL;
}

enum MHD_Result h_static(req_t *r)
{
    api_t *a = r->a;
    const char *url = r->url;
    if (!a->static_root || url[0] != '/')
        return reply_error(r, 404, "%.200s: not found", url);
    /* no dot segments, no hidden files; MHD has already percent-decoded url */
    for (const char *p = url; *p;) {
        p++;
        const char *e = strchr(p, '/');
        size_t n = e ? (size_t)(e - p) : strlen(p);
        if (n == 2 && p[0] == '.' && p[1] == '.')
            return reply_error(r, 400, "path: '..' is not allowed");
        if (n > 0 && p[0] == '.')
            return reply_error(r, 404, "%.200s: not found", url);
        p += n;
    }
    if (strchr(url, '\\'))
        return reply_error(r, 404, "%.200s: not found", url);
    char path[PATH_MAX], real[PATH_MAX];
    size_t ul = strlen(url);
    int n = snprintf(path, sizeof path, "%s%s%s", a->static_root, url,
                     url[ul - 1] == '/' ? "index.html" : "");
    if (n < 0 || (size_t)n >= sizeof path || !realpath(path, real))
        return reply_error(r, 404, "%.200s: not found", url);
    size_t rl = strlen(a->static_root);
    if (strncmp(real, a->static_root, rl) != 0 || (real[rl] != '/' && real[rl] != '\0'))
        return reply_error(r, 404, "%.200s: not found", url); /* a link out of static_dir */
    struct stat st;
    if (stat(real, &st) != 0)
        return reply_error(r, 404, "%.200s: not found", url);
    if (S_ISDIR(st.st_mode)) {
        /* "/sub" -> "/sub/", so that the page's relative links work */
        char loc[PATH_MAX];
        snprintf(loc, sizeof loc, "%s/", url);
        return reply_error_h(r, 301, "moved", MHD_HTTP_HEADER_LOCATION, loc, "see %.200s/", url);
    }
    const char *type = mime_of(path);
    if (!S_ISREG(st.st_mode) || !type)
        return reply_error(r, 404, "%.200s: not found", url);
    int fd = open(real, O_RDONLY | O_CLOEXEC);
    if (fd < 0)
        return reply_error(r, 404, "%.200s: not found", url);
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        close(fd);
        return reply_error(r, 404, "%.200s: not found", url);
    }
    struct MHD_Response *resp = MHD_create_response_from_fd64((uint64_t)st.st_size, fd);
    if (!resp) {
        close(fd);
        return MHD_NO;
    }
    return send_response(r, 200, resp, type, CACHE_NO_CACHE);
}
