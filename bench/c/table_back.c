/* fragmodel.flight.lanes._lane_table_back written in C, the same operations in the same order (no
   fused multiply-add: build with -ffp-contract=off), for bench/bench_leaf_c.py: is a C kernel a way
   to a faster lane kernel (issue 13)? Not part of the package. Gravity is hoisted out of the loop
   (vz - 0.0 is vz bit for bit, -0.0 included). */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#define KS 32
enum {IX,IY,IZ,IVX,IVY,IVZ,IQW,IQX,IQY,IQZ,IP,IQ,IR};
enum {P_INV_M=0,P_AREA=1,P_LEN=2,P_I=3,P_II=12};
enum {S_SPEED=3,S_C=4,S_RHO=16,S_W00=20,S_W10=21,S_W01=22,S_W11=23,S_TM=24};
#define G 9.80665
static inline double blend(const double *restrict CC,long r,long l,double w00,double w10,double w01,double w11,double tm){
  double v=(w00*CC[r*KS+l]+w10*CC[(r+1)*KS+l]+w01*CC[(r+2)*KS+l]+w11*CC[(r+3)*KS+l]);
  double v2=(w00*CC[(r+4)*KS+l]+w10*CC[(r+5)*KS+l]+w01*CC[(r+6)*KS+l]+w11*CC[(r+7)*KS+l]);
  double vb=(1.0-tm)*v+tm*v2; return tm>0.0?vb:v;}
__attribute__((noinline)) void back(const double *restrict Y,double *restrict OUT,const double *restrict S,const double *restrict P,const double *restrict CC,long w,int gravity){
  const double gz=gravity?G:0.0;
#pragma omp simd
  for(long l=0;l<w;l++){
    double w00=S[S_W00*KS+l],w10=S[S_W10*KS+l],w01=S[S_W01*KS+l],w11=S[S_W11*KS+l],tm=S[S_TM*KS+l];
    double cf0=blend(CC,0,l,w00,w10,w01,w11,tm),cf1=blend(CC,8,l,w00,w10,w01,w11,tm),cf2=blend(CC,16,l,w00,w10,w01,w11,tm);
    double cf3=blend(CC,24,l,w00,w10,w01,w11,tm),cf4=blend(CC,32,l,w00,w10,w01,w11,tm),cf5=blend(CC,40,l,w00,w10,w01,w11,tm);
    double qw=Y[IQW*KS+l],qx=Y[IQX*KS+l],qy=Y[IQY*KS+l],qz=Y[IQZ*KS+l],p=Y[IP*KS+l],q=Y[IQ*KS+l],r=Y[IR*KS+l];
    OUT[IX*KS+l]=Y[IVX*KS+l];OUT[IY*KS+l]=Y[IVY*KS+l];OUT[IZ*KS+l]=Y[IVZ*KS+l];
    OUT[IQW*KS+l]=0.5*(-qx*p-qy*q-qz*r);OUT[IQX*KS+l]=0.5*(qw*p+qy*r-qz*q);
    OUT[IQY*KS+l]=0.5*(qw*q-qx*r+qz*p);OUT[IQZ*KS+l]=0.5*(qw*r+qx*q-qy*p);
    double speed=S[S_SPEED*KS+l];
    double qa=0.5*S[S_RHO*KS+l]*speed*speed*P[P_AREA*KS+l];
    double fbx=qa*cf0,fby=qa*cf1,fbz=qa*cf2,qal=qa*P[P_LEN*KS+l];
    double mx=qal*cf3,my=qal*cf4,mz=qal*cf5;
    double fx=S[(S_C+0)*KS+l]*fbx+S[(S_C+1)*KS+l]*fby+S[(S_C+2)*KS+l]*fbz;
    double fy=S[(S_C+3)*KS+l]*fbx+S[(S_C+4)*KS+l]*fby+S[(S_C+5)*KS+l]*fbz;
    double fz=S[(S_C+6)*KS+l]*fbx+S[(S_C+7)*KS+l]*fby+S[(S_C+8)*KS+l]*fbz;
    int on=speed>0.0; fx=on?fx:0;fy=on?fy:0;fz=on?fz:0;mx=on?mx:0;my=on?my:0;mz=on?mz:0;
    double inv_m=P[P_INV_M*KS+l];
    OUT[IVX*KS+l]=fx*inv_m;OUT[IVY*KS+l]=fy*inv_m;double vz=fz*inv_m;OUT[IVZ*KS+l]=vz-gz;
    double lx=P[(P_I+0)*KS+l]*p+P[(P_I+1)*KS+l]*q+P[(P_I+2)*KS+l]*r;
    double ly=P[(P_I+3)*KS+l]*p+P[(P_I+4)*KS+l]*q+P[(P_I+5)*KS+l]*r;
    double lz=P[(P_I+6)*KS+l]*p+P[(P_I+7)*KS+l]*q+P[(P_I+8)*KS+l]*r;
    double rx=mx-(q*lz-r*ly),ry=my-(r*lx-p*lz),rz=mz-(p*ly-q*lx);
    OUT[IP*KS+l]=P[(P_II+0)*KS+l]*rx+P[(P_II+1)*KS+l]*ry+P[(P_II+2)*KS+l]*rz;
    OUT[IQ*KS+l]=P[(P_II+3)*KS+l]*rx+P[(P_II+4)*KS+l]*ry+P[(P_II+5)*KS+l]*rz;
    OUT[IR*KS+l]=P[(P_II+6)*KS+l]*rx+P[(P_II+7)*KS+l]*ry+P[(P_II+8)*KS+l]*rz;
  }
}
int main(int argc, char **argv) {
    /* usage: table_back REPS OUTFILE: prints "min median" ns per lane over 7 timed repetitions of REPS
       calls over 32 lanes, and writes the 13 x 32 derivative array to OUTFILE (raw float64) */
    static double Y[13 * KS], OUT[13 * KS], S[30 * KS], P[21 * KS], CC[48 * KS];
    for (int i = 0; i < 13 * KS; i++) Y[i] = 0.1 + i * 1e-3;
    for (int i = 0; i < 30 * KS; i++) S[i] = 0.3 + i * 1e-4;
    for (int i = 0; i < 21 * KS; i++) P[i] = 0.2 + i * 1e-4;
    for (int i = 0; i < 48 * KS; i++) CC[i] = 0.01 * i;
    long R = atol(argv[1]);
    double ns[7];
    for (int rep = 0; rep < 7; rep++) {
        struct timespec a, b;
        clock_gettime(CLOCK_MONOTONIC, &a);
        for (long k = 0; k < R; k++) {
            back(Y, OUT, S, P, CC, 32, 0);
            __asm__ volatile("" ::"r"(OUT) : "memory");
        }
        clock_gettime(CLOCK_MONOTONIC, &b);
        ns[rep] = ((b.tv_sec - a.tv_sec) + (b.tv_nsec - a.tv_nsec) * 1e-9) / R / 32 * 1e9;
    }
    for (int i = 1; i < 7; i++)
        for (int j = i; j > 0 && ns[j] < ns[j - 1]; j--) { double t = ns[j]; ns[j] = ns[j - 1]; ns[j - 1] = t; }
    printf("%.3f %.3f\n", ns[0], ns[3]);
    FILE *f = fopen(argv[2], "wb");
    fwrite(OUT, sizeof(double), 13 * KS, f);
    fclose(f);
    return 0;
}
