/* A compiled CasADi function as the engines' C loops call it (its generated C interface; hinfwalk.sim._c_calls). */
typedef long long hw_int; /* casadi_int */
typedef int (*hw_casadi_fn)(const double** arg, double** res, hw_int* iw, double* w, int mem);

typedef struct {
    hw_casadi_fn fn;
    const double** arg;
    double** res;
    hw_int* iw;
    double* w;
    int mem;
} HwCall;
