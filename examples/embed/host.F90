! host.F90: the Fortran 2008 twin of host.c, calling the emitted C through iso_c_binding.
!   host_f90 STATE.txt [DT [STEPS]]        (same input and output formats as host.c)
! Preprocessed (.F90): pick the model with
!   -DMODEL_DIM=2 -DMODEL_EVALUATE='"polytrope_2d_evaluate"'
!   -DMODEL_ERROR_STRING='"polytrope_2d_error_string"' [-DMODEL_HAS_PRESSURE=0]
! The derived type particles mirrors NAME_particles of NAME.h field by field.
#ifndef MODEL_HAS_PRESSURE
#define MODEL_HAS_PRESSURE 1
#endif
module model
  use iso_c_binding
  implicit none
  integer, parameter :: dim = MODEL_DIM

  type, bind(c) :: particles
    integer(c_size_t) :: n
    type(c_ptr) :: x
#if MODEL_DIM >= 2
    type(c_ptr) :: y
#endif
#if MODEL_DIM >= 3
    type(c_ptr) :: z
#endif
    type(c_ptr) :: vx
#if MODEL_DIM >= 2
    type(c_ptr) :: vy
#endif
#if MODEL_DIM >= 3
    type(c_ptr) :: vz
#endif
    type(c_ptr) :: m, h, rho, drho_dt, ax
#if MODEL_DIM >= 2
    type(c_ptr) :: ay
#endif
#if MODEL_DIM >= 3
    type(c_ptr) :: az
#endif
#if MODEL_HAS_PRESSURE
    type(c_ptr) :: pressure, du_dt
#endif
    type(c_ptr) :: energy
  end type particles

  type, bind(c) :: options
    integer(c_int) :: num_threads
    type(c_ptr) :: workspace = c_null_ptr  ! null: scratch memory allocated per call
  end type options

  interface
    integer(c_int) function model_evaluate(p, opt, error_index) bind(c, name=MODEL_EVALUATE)
      import :: particles, options, c_int, c_size_t
      type(particles), intent(in) :: p
      type(options), intent(in) :: opt
      integer(c_size_t), intent(out) :: error_index
    end function model_evaluate
    type(c_ptr) function model_error_string(code) bind(c, name=MODEL_ERROR_STRING)
      import :: c_ptr, c_int
      integer(c_int), value :: code
    end function model_error_string
  end interface

contains

  function c_string(ptr) result(text)
    type(c_ptr), intent(in) :: ptr
    character(len=:), allocatable :: text
    character(kind=c_char), pointer :: chars(:)
    integer :: length
    call c_f_pointer(ptr, chars, [4096])
    length = 0
    do while (chars(length + 1) /= c_null_char)
      length = length + 1
    end do
    allocate(character(len=length) :: text)
    text = transfer(chars(1:length), text)
  end function c_string

  ! a, rho, ... of the current (x, v); stops with the error string on failure.
  subroutine evaluate(n, x, v, m, h, a, rho, drho_dt, pressure, du_dt, energy)
    integer(c_size_t), intent(in) :: n
    real(c_double), target, intent(in) :: x(n, dim), v(n, dim), m(n), h(n)
    real(c_double), target, intent(inout) :: a(n, dim), rho(n), drho_dt(n), pressure(n), &
                                             du_dt(n), energy(n)
    type(particles) :: p
    type(options) :: opt
    integer(c_size_t) :: bad
    integer(c_int) :: code
    p%n = n
    p%x = c_loc(x(1, 1)); p%vx = c_loc(v(1, 1)); p%ax = c_loc(a(1, 1))
#if MODEL_DIM >= 2
    p%y = c_loc(x(1, 2)); p%vy = c_loc(v(1, 2)); p%ay = c_loc(a(1, 2))
#endif
#if MODEL_DIM >= 3
    p%z = c_loc(x(1, 3)); p%vz = c_loc(v(1, 3)); p%az = c_loc(a(1, 3))
#endif
    p%m = c_loc(m); p%h = c_loc(h); p%rho = c_loc(rho); p%drho_dt = c_loc(drho_dt)
    p%energy = c_loc(energy)
#if MODEL_HAS_PRESSURE
    p%pressure = c_loc(pressure); p%du_dt = c_loc(du_dt)
#else
    if (.false.) pressure(1) = du_dt(1)
#endif
    opt%num_threads = 1
    bad = -1
    code = model_evaluate(p, opt, bad)
    if (code /= 0) then
      if (bad >= 0) then
        write (0, '(4a,a,i0,a,i0,a)') 'error: ', MODEL_EVALUATE, ': ', &
          c_string(model_error_string(code)), ' (code ', code, ', particle ', bad, ')'
      else
        write (0, '(4a,a,i0,a)') 'error: ', MODEL_EVALUATE, ': ', &
          c_string(model_error_string(code)), ' (code ', code, ')'
      end if
      stop 1
    end if
  end subroutine evaluate
end module model

program host
  use model
  implicit none
  character(len=4096) :: path, arg
  integer :: unit, d, k, step, steps, ios
  integer(c_size_t) :: n, i
  real(c_double) :: dt, total
  real(c_double), allocatable :: x(:, :), v(:, :), a(:, :), m(:), h(:), rho(:), drho_dt(:), &
                                 pressure(:), du_dt(:), energy(:)

  if (command_argument_count() < 1) then
    write (0, '(a)') 'usage: host_f90 STATE.txt [DT [STEPS]]'
    stop 2
  end if
  call get_command_argument(1, path)
  dt = 1d-3
  steps = 20
  if (command_argument_count() >= 2) then
    call get_command_argument(2, arg)
    read (arg, *) dt
  end if
  if (command_argument_count() >= 3) then
    call get_command_argument(3, arg)
    read (arg, *) steps
  end if

  open (newunit=unit, file=trim(path), status='old', action='read', iostat=ios)
  if (ios == 0) read (unit, *, iostat=ios) n, d
  if (ios /= 0 .or. d /= dim) then
    write (0, '(a)') 'error: '//trim(path)//': cannot read the ''N d'' line'
    stop 1
  end if
  allocate (x(n, dim), v(n, dim), a(n, dim), m(n), h(n), rho(n), drho_dt(n), pressure(n), &
            du_dt(n), energy(n))
  do i = 1, n
    read (unit, *, iostat=ios) (x(i, k), k = 1, dim), (v(i, k), k = 1, dim), m(i), h(i)
    if (ios /= 0) then
      write (0, '(a,i0)') 'error: '//trim(path)//': cannot read particle ', i - 1
      stop 1
    end if
  end do
  close (unit)

  call evaluate(n, x, v, m, h, a, rho, drho_dt, pressure, du_dt, energy)
  do step = 1, steps
    v = v + 0.5d0 * dt * a
    x = x + dt * v
    call evaluate(n, x, v, m, h, a, rho, drho_dt, pressure, du_dt, energy)
    v = v + 0.5d0 * dt * a
  end do
  call evaluate(n, x, v, m, h, a, rho, drho_dt, pressure, du_dt, energy)

  do i = 1, n
    write (*, '(a,i0,*(1x,es25.17e3))') 'particle ', i - 1, x(i, :), v(i, :), rho(i), a(i, :)
  end do
  write (*, '(a)', advance='no') 'momentum'
  do k = 1, dim
    total = 0
    do i = 1, n
      total = total + m(i) * v(i, k)
    end do
    write (*, '(1x,es25.17e3)', advance='no') total
  end do
  write (*, '(a)') ''
  deallocate (x, v, a, m, h, rho, drho_dt, pressure, du_dt, energy)
end program host
