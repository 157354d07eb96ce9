use std::time::Instant;
fn main() {
    let t = Instant::now();
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::PRIMARY;
    let a = pollster::block_on(wgpu::Instance::new(desc).enumerate_adapters(wgpu::Backends::PRIMARY));
    println!("vulkan enumerate {} adapters: {:?}", a.len(), t.elapsed());
    let t = Instant::now();
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::GL;
    let inst = wgpu::Instance::new(desc);
    println!("gl instance: {:?}", t.elapsed());
    let adapter = pollster::block_on(inst.request_adapter(&Default::default())).unwrap();
    println!("gl adapter: {:?} {:?}", t.elapsed(), adapter.get_info().device_type);
    let (d, _q) = pollster::block_on(adapter.request_device(&Default::default())).unwrap();
    println!("gl device: {:?}", t.elapsed());
    drop(d);
    let t = Instant::now();
    let c = straighten::Corrector::new().unwrap();
    println!("Corrector::new: {:?}", t.elapsed());
    drop(c);
}
