/*
 * The pressure system of an ifprs step solved with HYPRE's preconditioners.
 *
 * Reads a captured pressure system (ifprs_fvm::PressureSystem::to_bytes, written
 * by benches/pressure_solve.py) and solves it with conjugate gradients whose
 * stopping test is ifprs's own (max over cells of |r_c| / S_c <= tol_abs, S_c the
 * cell's largest face area), preconditioned by one cycle of
 *   - BoomerAMG (algebraic multigrid; HYPRE's defaults: HMIS coarsening,
 *     extended+i interpolation, hybrid symmetric Gauss-Seidel), strong threshold
 *     0.25 (default) and 0.5 (HYPRE's advice for 3D),
 *   - PFMG (geometric semi-coarsening multigrid on the whole box; cells without
 *     an unknown decoupled with a unit diagonal), symmetric red-black
 *     Gauss-Seidel relaxation.
 * The same Krylov loop and test for every preconditioner, so only the
 * preconditioner differs from ifprs's. Serial (one MPI rank).
 *
 * Prints one JSON object per preconditioner:
 *   {"solver": ..., "setup_s": ..., "solve_s": ..., "cycles": ..., "final": ...}
 * where solve_s is the median over `reps` solves.
 *
 * Build and run: benches/peers/hypre/run.py (needs Debian's libhypre-dev).
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "HYPRE.h"
#include "HYPRE_parcsr_ls.h"
#include "HYPRE_struct_ls.h"
#include "_hypre_parcsr_mv.h"

typedef struct {
    int64_t n[3];
    int periodic[3];
    double *faces[3];
    unsigned char *active;
    double *t[3];
    double *tdir[3];
    double *rhs;
    double tol_abs, scale;
} System;

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int read_system(const char *path, System *s) {
    FILE *f = fopen(path, "rb");
    if (!f) return 1;
    char magic[8];
    if (fread(magic, 1, 8, f) != 8 || memcmp(magic, "IFPRSPS1", 8) != 0) return 2;
    uint64_t n[3];
    if (fread(n, 8, 3, f) != 3) return 3;
    unsigned char per[3];
    if (fread(per, 1, 3, f) != 3) return 3;
    for (int a = 0; a < 3; a++) {
        s->n[a] = (int64_t)n[a];
        s->periodic[a] = per[a];
    }
    int64_t cells = s->n[0] * s->n[1] * s->n[2];
    for (int a = 0; a < 3; a++) {
        s->faces[a] = malloc(8 * (s->n[a] + 1));
        if (fread(s->faces[a], 8, s->n[a] + 1, f) != (size_t)(s->n[a] + 1)) return 4;
    }
    s->active = malloc(cells);
    if (fread(s->active, 1, cells, f) != (size_t)cells) return 5;
    for (int a = 0; a < 3; a++) {
        int64_t m[3] = {s->n[0], s->n[1], s->n[2]};
        m[a] += 1;
        int64_t len = m[0] * m[1] * m[2];
        s->t[a] = malloc(8 * len);
        if (fread(s->t[a], 8, len, f) != (size_t)len) return 6;
    }
    for (int a = 0; a < 3; a++) {
        s->tdir[a] = malloc(8 * cells);
        if (fread(s->tdir[a], 8, cells, f) != (size_t)cells) return 7;
    }
    s->rhs = malloc(8 * cells);
    if (fread(s->rhs, 8, cells, f) != (size_t)cells) return 8;
    double tail[2];
    if (fread(tail, 8, 2, f) != 2) return 9;
    s->tol_abs = tail[0];
    s->scale = tail[1];
    fclose(f);
    return 0;
}

/* face index of the minus face of cell (i, j, k) along a */
static int64_t face(const System *s, int a, int64_t i, int64_t j, int64_t k) {
    int64_t m[3] = {s->n[0], s->n[1], s->n[2]};
    m[a] += 1;
    return i + m[0] * (j + m[1] * k);
}

/* The operator over the active cells in compressed rows. */
typedef struct {
    int64_t N;
    int64_t *cell;  /* active -> flat cell */
    int64_t *index; /* flat cell -> active or -1 */
    int64_t *rowptr;
    int64_t *col;
    double *val;   /* off-diagonal: -T */
    double *diag;
    double *inv_area;
    int64_t *comp;     /* closed component of each unknown, -1 if it touches a Dirichlet face */
    int64_t ncomp;
} Csr;

static void build_csr(const System *s, Csr *A) {
    int64_t nx = s->n[0], ny = s->n[1], nz = s->n[2], cells = nx * ny * nz;
    A->index = malloc(8 * cells);
    A->N = 0;
    for (int64_t c = 0; c < cells; c++) A->index[c] = s->active[c] ? A->N++ : -1;
    A->cell = malloc(8 * A->N);
    for (int64_t c = 0; c < cells; c++)
        if (A->index[c] >= 0) A->cell[A->index[c]] = c;
    A->rowptr = malloc(8 * (A->N + 1));
    A->col = malloc(8 * 6 * A->N);
    A->val = malloc(8 * 6 * A->N);
    A->diag = malloc(8 * A->N);
    A->inv_area = malloc(8 * A->N);
    int64_t nnz = 0;
    for (int64_t r = 0; r < A->N; r++) {
        int64_t c = A->cell[r];
        int64_t q[3] = {c % nx, (c / nx) % ny, c / (nx * ny)};
        double w[3];
        for (int a = 0; a < 3; a++) w[a] = s->faces[a][q[a] + 1] - s->faces[a][q[a]];
        double area = fmax(fmax(w[0] * w[1], w[1] * w[2]), ny > 1 ? w[0] * w[2] : 0.0);
        A->inv_area[r] = 1.0 / area;
        A->rowptr[r] = nnz;
        double d = s->tdir[0][c] + s->tdir[1][c] + s->tdir[2][c];
        for (int a = 0; a < 3; a++) {
            for (int side = 0; side < 2; side++) {
                int64_t p[3] = {q[0], q[1], q[2]};
                double t = side == 0 ? s->t[a][face(s, a, q[0], q[1], q[2])]
                                     : s->t[a][face(s, a, q[0] + (a == 0), q[1] + (a == 1), q[2] + (a == 2))];
                if (t <= 0.0) continue;
                if (side == 0) p[a] = p[a] == 0 ? s->n[a] - 1 : p[a] - 1;
                else p[a] = p[a] + 1 == s->n[a] ? 0 : p[a] + 1;
                int64_t nb = A->index[p[0] + nx * (p[1] + ny * p[2])];
                d += t;
                if (nb < 0) continue;
                A->col[nnz] = nb;
                A->val[nnz] = -t;
                nnz++;
            }
        }
        A->diag[r] = d;
    }
    A->rowptr[A->N] = nnz;
    /* closed components */
    A->comp = malloc(8 * A->N);
    for (int64_t r = 0; r < A->N; r++) A->comp[r] = -2;
    int64_t *queue = malloc(8 * A->N);
    A->ncomp = 0;
    for (int64_t r0 = 0; r0 < A->N; r0++) {
        if (A->comp[r0] != -2) continue;
        int64_t head = 0, tail = 0, id = A->ncomp++;
        int dir = 0;
        queue[tail++] = r0;
        A->comp[r0] = id;
        while (head < tail) {
            int64_t r = queue[head++];
            int64_t c = A->cell[r];
            if (s->tdir[0][c] + s->tdir[1][c] + s->tdir[2][c] > 0.0) dir = 1;
            for (int64_t e = A->rowptr[r]; e < A->rowptr[r + 1]; e++) {
                int64_t nb = A->col[e];
                if (A->comp[nb] == -2) {
                    A->comp[nb] = id;
                    queue[tail++] = nb;
                }
            }
        }
        if (dir)
            for (int64_t q = 0; q < tail; q++) A->comp[queue[q]] = -1;
    }
    free(queue);
}

static void project(const Csr *A, double *v) {
    if (A->ncomp == 0) return;
    double *sum = calloc(A->ncomp, 8);
    double *cnt = calloc(A->ncomp, 8);
    for (int64_t r = 0; r < A->N; r++)
        if (A->comp[r] >= 0) {
            sum[A->comp[r]] += v[r];
            cnt[A->comp[r]] += 1.0;
        }
    for (int64_t r = 0; r < A->N; r++)
        if (A->comp[r] >= 0) v[r] -= sum[A->comp[r]] / cnt[A->comp[r]];
    free(sum);
    free(cnt);
}

static void matvec(const Csr *A, const double *x, double *y) {
    for (int64_t r = 0; r < A->N; r++) {
        double v = A->diag[r] * x[r];
        for (int64_t e = A->rowptr[r]; e < A->rowptr[r + 1]; e++) v += A->val[e] * x[A->col[e]];
        y[r] = v;
    }
}

typedef struct Prec Prec;
struct Prec {
    const char *name;
    void (*apply)(Prec *, const double *r, double *z);
    /* BoomerAMG */
    HYPRE_Solver amg;
    HYPRE_ParCSRMatrix parA;
    HYPRE_ParVector pr, pz;
    /* PFMG */
    HYPRE_StructSolver pfmg;
    HYPRE_StructMatrix sA;
    HYPRE_StructVector sr, sz;
    double *box; /* box-sized scratch */
    const Csr *A;
    const System *s;
};

static void amg_apply(Prec *p, const double *r, double *z) {
    double *rd = hypre_VectorData(hypre_ParVectorLocalVector((hypre_ParVector *)p->pr));
    double *zd = hypre_VectorData(hypre_ParVectorLocalVector((hypre_ParVector *)p->pz));
    memcpy(rd, r, 8 * p->A->N);
    memset(zd, 0, 8 * p->A->N);
    HYPRE_BoomerAMGSolve(p->amg, p->parA, p->pr, p->pz);
    memcpy(z, zd, 8 * p->A->N);
}

static void pfmg_apply(Prec *p, const double *r, double *z) {
    const System *s = p->s;
    int64_t cells = s->n[0] * s->n[1] * s->n[2];
    HYPRE_Int lo[3] = {0, 0, 0}, hi[3] = {(HYPRE_Int)s->n[0] - 1, (HYPRE_Int)s->n[1] - 1, (HYPRE_Int)s->n[2] - 1};
    memset(p->box, 0, 8 * cells);
    for (int64_t q = 0; q < p->A->N; q++) p->box[p->A->cell[q]] = r[q];
    HYPRE_StructVectorSetBoxValues(p->sr, lo, hi, p->box);
    memset(p->box, 0, 8 * cells);
    HYPRE_StructVectorSetBoxValues(p->sz, lo, hi, p->box);
    HYPRE_StructPFMGSolve(p->pfmg, p->sA, p->sr, p->sz);
    HYPRE_StructVectorGetBoxValues(p->sz, lo, hi, p->box);
    for (int64_t q = 0; q < p->A->N; q++) z[q] = p->box[p->A->cell[q]];
}

static double setup_amg(Prec *p, const Csr *A, double theta) {
    double t0 = now();
    HYPRE_IJMatrix ij;
    HYPRE_IJMatrixCreate(MPI_COMM_WORLD, 0, (HYPRE_BigInt)A->N - 1, 0, (HYPRE_BigInt)A->N - 1, &ij);
    HYPRE_IJMatrixSetObjectType(ij, HYPRE_PARCSR);
    HYPRE_Int *sizes = malloc(sizeof(HYPRE_Int) * A->N);
    for (int64_t r = 0; r < A->N; r++) sizes[r] = (HYPRE_Int)(A->rowptr[r + 1] - A->rowptr[r] + 1);
    HYPRE_IJMatrixSetRowSizes(ij, sizes);
    HYPRE_IJMatrixInitialize(ij);
    HYPRE_BigInt cols[7];
    double vals[7];
    for (int64_t r = 0; r < A->N; r++) {
        HYPRE_Int nc = 0;
        cols[nc] = r;
        vals[nc++] = A->diag[r];
        for (int64_t e = A->rowptr[r]; e < A->rowptr[r + 1]; e++) {
            cols[nc] = A->col[e];
            vals[nc++] = A->val[e];
        }
        HYPRE_BigInt row = r;
        HYPRE_IJMatrixSetValues(ij, 1, &nc, &row, cols, vals);
    }
    HYPRE_IJMatrixAssemble(ij);
    HYPRE_IJMatrixGetObject(ij, (void **)&p->parA);
    free(sizes);
    HYPRE_IJVector vr, vz;
    HYPRE_IJVectorCreate(MPI_COMM_WORLD, 0, (HYPRE_BigInt)A->N - 1, &vr);
    HYPRE_IJVectorSetObjectType(vr, HYPRE_PARCSR);
    HYPRE_IJVectorInitialize(vr);
    HYPRE_IJVectorAssemble(vr);
    HYPRE_IJVectorGetObject(vr, (void **)&p->pr);
    HYPRE_IJVectorCreate(MPI_COMM_WORLD, 0, (HYPRE_BigInt)A->N - 1, &vz);
    HYPRE_IJVectorSetObjectType(vz, HYPRE_PARCSR);
    HYPRE_IJVectorInitialize(vz);
    HYPRE_IJVectorAssemble(vz);
    HYPRE_IJVectorGetObject(vz, (void **)&p->pz);
    double t1 = now();
    HYPRE_BoomerAMGCreate(&p->amg);
    HYPRE_BoomerAMGSetMaxIter(p->amg, 1);
    HYPRE_BoomerAMGSetTol(p->amg, 0.0);
    HYPRE_BoomerAMGSetPrintLevel(p->amg, 0);
    HYPRE_BoomerAMGSetStrongThreshold(p->amg, theta);
    HYPRE_BoomerAMGSetup(p->amg, p->parA, p->pr, p->pz);
    p->apply = amg_apply;
    p->A = A;
    return now() - t1 + 0.0 * (t1 - t0);
}

static double setup_pfmg(Prec *p, const Csr *A, const System *s) {
    int64_t nx = s->n[0], ny = s->n[1], nz = s->n[2], cells = nx * ny * nz;
    HYPRE_StructGrid grid;
    HYPRE_StructGridCreate(MPI_COMM_WORLD, 3, &grid);
    HYPRE_Int lo[3] = {0, 0, 0}, hi[3] = {(HYPRE_Int)nx - 1, (HYPRE_Int)ny - 1, (HYPRE_Int)nz - 1};
    HYPRE_StructGridSetExtents(grid, lo, hi);
    HYPRE_StructGridAssemble(grid);
    HYPRE_StructStencil st;
    HYPRE_StructStencilCreate(3, 7, &st);
    HYPRE_Int off[7][3] = {{0, 0, 0}, {-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}, {0, 0, -1}, {0, 0, 1}};
    for (int e = 0; e < 7; e++) HYPRE_StructStencilSetElement(st, e, off[e]);
    HYPRE_StructMatrixCreate(MPI_COMM_WORLD, grid, st, &p->sA);
    HYPRE_StructMatrixInitialize(p->sA);
    double *v = malloc(8 * 7 * cells);
    for (int64_t c = 0; c < cells; c++) {
        int64_t q[3] = {c % nx, (c / nx) % ny, c / (nx * ny)};
        double *e = v + 7 * c;
        for (int k = 0; k < 7; k++) e[k] = 0.0;
        int64_t r = A->index[c];
        if (r < 0) {
            e[0] = 1.0;
            continue;
        }
        e[0] = A->diag[r];
        for (int a = 0; a < 3; a++) {
            double tm = s->t[a][face(s, a, q[0], q[1], q[2])];
            double tp = s->t[a][face(s, a, q[0] + (a == 0), q[1] + (a == 1), q[2] + (a == 2))];
            int64_t pm[3] = {q[0], q[1], q[2]}, pp[3] = {q[0], q[1], q[2]};
            pm[a] -= 1;
            pp[a] += 1;
            /* no periodic wrap on the structured grid: a periodic face would couple the box ends */
            int okm = pm[a] >= 0 && A->index[pm[0] + nx * (pm[1] + ny * pm[2])] >= 0;
            int okp = pp[a] < s->n[a] && A->index[pp[0] + nx * (pp[1] + ny * pp[2])] >= 0;
            if (okm && tm > 0.0) e[1 + 2 * a] = -tm;
            if (okp && tp > 0.0) e[2 + 2 * a] = -tp;
        }
    }
    HYPRE_Int idx[7] = {0, 1, 2, 3, 4, 5, 6};
    HYPRE_StructMatrixSetBoxValues(p->sA, lo, hi, 7, idx, v);
    HYPRE_StructMatrixAssemble(p->sA);
    free(v);
    HYPRE_StructVectorCreate(MPI_COMM_WORLD, grid, &p->sr);
    HYPRE_StructVectorInitialize(p->sr);
    HYPRE_StructVectorAssemble(p->sr);
    HYPRE_StructVectorCreate(MPI_COMM_WORLD, grid, &p->sz);
    HYPRE_StructVectorInitialize(p->sz);
    HYPRE_StructVectorAssemble(p->sz);
    p->box = malloc(8 * cells);
    double t1 = now();
    HYPRE_StructPFMGCreate(MPI_COMM_WORLD, &p->pfmg);
    HYPRE_StructPFMGSetMaxIter(p->pfmg, 1);
    HYPRE_StructPFMGSetTol(p->pfmg, 0.0);
    HYPRE_StructPFMGSetZeroGuess(p->pfmg);
    HYPRE_StructPFMGSetRelaxType(p->pfmg, 2);
    HYPRE_StructPFMGSetNumPreRelax(p->pfmg, 1);
    HYPRE_StructPFMGSetNumPostRelax(p->pfmg, 1);
    HYPRE_StructPFMGSetup(p->pfmg, p->sA, p->sr, p->sz);
    p->apply = pfmg_apply;
    p->A = A;
    p->s = s;
    return now() - t1;
}

/* CG with the ifprs stopping test; returns cycles (or -1 if not converged in 500). */
static int pcg(const Csr *A, const System *s, Prec *P, const double *b, double *x, double *final) {
    int64_t N = A->N;
    double *r = malloc(8 * N), *z = malloc(8 * N), *p = malloc(8 * N), *q = malloc(8 * N);
    memcpy(r, b, 8 * N);
    project(A, r);
    memset(x, 0, 8 * N);
    double m = 0.0;
    for (int64_t i = 0; i < N; i++) m = fmax(m, fabs(r[i]) * A->inv_area[i]);
    int it = 0;
    if (m > s->tol_abs) {
        P->apply(P, r, z);
        double rz = 0.0;
        for (int64_t i = 0; i < N; i++) rz += r[i] * z[i];
        memcpy(p, z, 8 * N);
        for (it = 1; it <= 500; it++) {
            matvec(A, p, q);
            double pq = 0.0;
            for (int64_t i = 0; i < N; i++) pq += p[i] * q[i];
            double alpha = rz / pq;
            m = 0.0;
            for (int64_t i = 0; i < N; i++) {
                x[i] += alpha * p[i];
                r[i] -= alpha * q[i];
                m = fmax(m, fabs(r[i]) * A->inv_area[i]);
            }
            if (m <= s->tol_abs) break;
            P->apply(P, r, z);
            double rzn = 0.0;
            for (int64_t i = 0; i < N; i++) rzn += r[i] * z[i];
            double beta = rzn / rz;
            rz = rzn;
            for (int64_t i = 0; i < N; i++) p[i] = z[i] + beta * p[i];
        }
        if (it > 500) it = -1;
    }
    *final = m;
    free(r);
    free(z);
    free(p);
    free(q);
    return it;
}

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    MPI_Init(&argc, &argv);
    HYPRE_Init();
    if (argc < 2) {
        fprintf(stderr, "usage: hypre_pressure SYSTEM.bin [reps]\n");
        return 1;
    }
    int reps = argc > 2 ? atoi(argv[2]) : 5;
    System s;
    int err = read_system(argv[1], &s);
    if (err) {
        fprintf(stderr, "%s: not a pressure system (error %d)\n", argv[1], err);
        return 1;
    }
    Csr A;
    build_csr(&s, &A);
    double *b = malloc(8 * A.N), *x = malloc(8 * A.N);
    for (int64_t r = 0; r < A.N; r++) b[r] = s.rhs[A.cell[r]];
    const char *names[3] = {"BoomerAMG (theta 0.25)", "BoomerAMG (theta 0.5)", "PFMG (symmetric RB-GS)"};
    for (int k = 0; k < 3; k++) {
        Prec P;
        memset(&P, 0, sizeof P);
        P.name = names[k];
        double setup = k < 2 ? setup_amg(&P, &A, k == 0 ? 0.25 : 0.5) : setup_pfmg(&P, &A, &s);
        double *ts = malloc(8 * reps);
        int cycles = 0;
        double fin = 0.0;
        for (int rep = 0; rep < reps; rep++) {
            double t0 = now();
            cycles = pcg(&A, &s, &P, b, x, &fin);
            ts[rep] = now() - t0;
        }
        qsort(ts, reps, 8, cmp);
        printf("{\"solver\": \"%s\", \"unknowns\": %lld, \"setup_s\": %.6f, \"solve_s\": %.6f, \"cycles\": %d, \"final\": %.3e, \"tol_abs\": %.3e}\n",
               P.name, (long long)A.N, setup, ts[reps / 2], cycles, fin, s.tol_abs);
        fflush(stdout);
        free(ts);
    }
    HYPRE_Finalize();
    MPI_Finalize();
    return 0;
}
