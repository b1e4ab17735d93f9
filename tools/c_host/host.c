/*
 * A minimal plain-C FMI 2.0 co-simulation host for armguard: loads ArmGuard.fmu and
 * TwoLinkArm.fmu (already extracted), runs the paper-high scenario Gauss–Seidel
 * (reference computed here, guard before plant, no delay) and writes a CSV.
 *
 *   host GUARD_DIR ARM_DIR OUT.csv [T_END] [DT]
 *
 * What a host needs for pythonfmu FMUs (DESIGN §3a): libpython loaded globally before the
 * FMU (this host links -lpython3.11), the interpreter pointed at the environment that has
 * numpy/numba (PYTHONEXECUTABLE or PYTHONHOME+PYTHONPATH), and a call of each library's
 * finalizePythonInterpreter() after all instances are freed (pythonfmu's exit path is not
 * safe without it).
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

typedef void *fmi2Component;
typedef int fmi2Status; /* 0 ok, 1 warning, 2 discard, 3 error, 4 fatal, 5 pending */
typedef unsigned int fmi2ValueReference;
typedef struct {
    void (*logger)(void *, const char *, fmi2Status, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*Instantiate_t)(const char *, int, const char *, const char *,
                                       const fmi2CallbackFunctions *, int, int);
typedef fmi2Status (*Setup_t)(fmi2Component, int, double, double, int, double);
typedef fmi2Status (*Comp_t)(fmi2Component);
typedef void (*Free_t)(fmi2Component);
typedef fmi2Status (*SetReal_t)(fmi2Component, const fmi2ValueReference *, size_t, const double *);
typedef fmi2Status (*GetReal_t)(fmi2Component, const fmi2ValueReference *, size_t, double *);
typedef fmi2Status (*GetInt_t)(fmi2Component, const fmi2ValueReference *, size_t, int *);
typedef fmi2Status (*DoStep_t)(fmi2Component, double, double, int);
typedef void (*Finalize_t)(void);

typedef struct {
    void *lib;
    char dir[4096];
    char guid[256];
    char *xml;
    Instantiate_t instantiate;
    Setup_t setup;
    Comp_t enter, exit_, terminate;
    Free_t free_;
    SetReal_t setReal;
    GetReal_t getReal;
    GetInt_t getInt;
    DoStep_t doStep;
    Finalize_t finalize;
    fmi2Component c;
} Fmu;

static void logger(void *env, const char *name, fmi2Status st, const char *cat, const char *msg, ...) {
    (void)env;
    if (st == 0) return;
    va_list ap;
    va_start(ap, msg);
    fprintf(stderr, "[%s %d %s] ", name, st, cat);
    vfprintf(stderr, msg, ap);
    fprintf(stderr, "\n");
    va_end(ap);
}

static char *slurp(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *s = malloc(n + 1);
    if (fread(s, 1, n, f) != (size_t)n) { fclose(f); free(s); return NULL; }
    s[n] = 0;
    fclose(f);
    return s;
}

static int attr(const char *from, const char *key, char *out, size_t n) {
    const char *p = strstr(from, key);
    if (!p) return -1;
    p += strlen(key);
    const char *q = strchr(p, '"');
    if (!q || (size_t)(q - p) >= n) return -1;
    memcpy(out, p, q - p);
    out[q - p] = 0;
    return 0;
}

static fmi2ValueReference vr(const Fmu *f, const char *name) {
    char key[128], buf[32];
    snprintf(key, sizeof key, "name=\"%s\"", name);
    const char *p = strstr(f->xml, key);
    if (!p || attr(p, "valueReference=\"", buf, sizeof buf)) {
        fprintf(stderr, "variable %s not found in %s\n", name, f->dir);
        exit(2);
    }
    return (fmi2ValueReference)strtoul(buf, NULL, 10);
}

static void *sym(void *lib, const char *name, int required) {
    void *s = dlsym(lib, name);
    if (!s && required) { fprintf(stderr, "missing symbol %s\n", name); exit(2); }
    return s;
}

static void load(Fmu *f, const char *dir, const char *model) {
    char path[4200];
    snprintf(f->dir, sizeof f->dir, "%s", dir);
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    f->xml = slurp(path);
    if (!f->xml || attr(f->xml, "guid=\"", f->guid, sizeof f->guid)) { fprintf(stderr, "bad %s\n", path); exit(2); }
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, model);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib) { fprintf(stderr, "dlopen %s: %s\n", path, dlerror()); exit(2); }
    f->instantiate = (Instantiate_t)sym(f->lib, "fmi2Instantiate", 1);
    f->setup = (Setup_t)sym(f->lib, "fmi2SetupExperiment", 1);
    f->enter = (Comp_t)sym(f->lib, "fmi2EnterInitializationMode", 1);
    f->exit_ = (Comp_t)sym(f->lib, "fmi2ExitInitializationMode", 1);
    f->terminate = (Comp_t)sym(f->lib, "fmi2Terminate", 1);
    f->free_ = (Free_t)sym(f->lib, "fmi2FreeInstance", 1);
    f->setReal = (SetReal_t)sym(f->lib, "fmi2SetReal", 1);
    f->getReal = (GetReal_t)sym(f->lib, "fmi2GetReal", 1);
    f->getInt = (GetInt_t)sym(f->lib, "fmi2GetInteger", 1);
    f->doStep = (DoStep_t)sym(f->lib, "fmi2DoStep", 1);
    f->finalize = (Finalize_t)sym(f->lib, "finalizePythonInterpreter", 0);
}

static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static void start(Fmu *f, const char *name, double t_end) {
    char uri[4200];
    snprintf(uri, sizeof uri, "file://%s/resources", f->dir);
    f->c = f->instantiate(name, 1 /* fmi2CoSimulation */, f->guid, uri, &callbacks, 0, 1);
    if (!f->c) { fprintf(stderr, "fmi2Instantiate(%s) failed (check PYTHONEXECUTABLE)\n", name); exit(3); }
    if (f->setup(f->c, 0, 0.0, 0.0, 1, t_end) > 1 || f->enter(f->c) > 1 || f->exit_(f->c) > 1) {
        fprintf(stderr, "initialization of %s failed\n", name);
        exit(3);
    }
}

/* The paper's reference, eq 41-42. */
static void reference(double t, double *q, double *dq) {
    if (t < 1.6) {
        q[0] = -0.5 + 2.0 * t; q[1] = 0.4 + 1.4 * t; dq[0] = 2.0; dq[1] = 1.4;
    } else {
        q[0] = 2.7 - 0.5 * (t - 1.6); q[1] = 2.64 - (t - 1.6) / 3.0; dq[0] = -0.5; dq[1] = -1.0 / 3.0;
    }
}

int main(int argc, char **argv) {
    if (argc < 4) { fprintf(stderr, "usage: %s GUARD_DIR ARM_DIR OUT.csv [T_END] [DT]\n", argv[0]); return 2; }
    double t_end = argc > 4 ? atof(argv[4]) : 5.0;
    double dt = argc > 5 ? atof(argv[5]) : 1e-3;
    if (!(t_end > 0) || !(dt > 0)) { fprintf(stderr, "T_END and DT must be > 0\n"); return 2; }
    Fmu g = {0}, a = {0};
    load(&g, argv[1], "ArmGuard");
    load(&a, argv[2], "TwoLinkArm");
    start(&g, "guard", t_end);
    start(&a, "arm", t_end);
    const char *gin[] = {"q1", "q2", "dq1", "dq2", "q1_ref", "q2_ref", "dq1_ref", "dq2_ref", "ddq1_ref", "ddq2_ref"};
    const char *aout[] = {"q1", "q2", "dq1", "dq2", "violation"};
    fmi2ValueReference vgin[10], vaout[5], vgout[2], vmode[1], vain[2];
    for (int i = 0; i < 10; i++) vgin[i] = vr(&g, gin[i]);
    for (int i = 0; i < 5; i++) vaout[i] = vr(&a, aout[i]);
    vgout[0] = vr(&g, "tau1"); vgout[1] = vr(&g, "tau2"); vmode[0] = vr(&g, "mode");
    vain[0] = vr(&a, "tau1"); vain[1] = vr(&a, "tau2");
    FILE *out = fopen(argv[3], "w");
    if (!out) { fprintf(stderr, "cannot write %s\n", argv[3]); return 2; }
    fprintf(out, "t,q1,q2,dq1,dq2,tau1,tau2,mode,violation\n");
    long n = (long)(t_end / dt + 0.5);
    int bad = 0;
    for (long k = 0; k <= n; k++) {
        double t = k * dt, s[5], in[10], tau[2] = {0, 0};
        int mode = -1;
        a.getReal(a.c, vaout, 5, s);
        if (k < n) {
            double q[2], dq[2];
            reference(t, q, dq);
            double v[10] = {s[0], s[1], s[2], s[3], q[0], q[1], dq[0], dq[1], 0.0, 0.0};
            memcpy(in, v, sizeof v);
            g.setReal(g.c, vgin, 10, in);
            if (g.doStep(g.c, t, dt, 1) > 1) bad = 1;
            g.getReal(g.c, vgout, 2, tau);
            g.getInt(g.c, vmode, 1, &mode);
            a.setReal(a.c, vain, 2, tau);
            if (a.doStep(a.c, t, dt, 1) > 1) bad = 1;
        }
        fprintf(out, "%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%d,%.17g\n", t, s[0], s[1], s[2], s[3],
                tau[0], tau[1], mode, s[4]);
    }
    fclose(out);
    g.terminate(g.c); a.terminate(a.c);
    g.free_(g.c); a.free_(a.c);
    /* pythonfmu keeps one interpreter per library; finalize it before unloading. */
    if (g.finalize) g.finalize();
    if (a.finalize && a.finalize != g.finalize) a.finalize();
    free(g.xml); free(a.xml);
    fflush(stdout);
    fflush(stderr);
    /* Skip C++ static destructors of the wrapper (pythonfmu issue #228): leave cleanly. */
    _exit(bad ? 4 : 0);
}
