mod common;
use common::*;
use dem::runtime::*;

#[test]
fn smoke() {
    let device = Device::from_env().unwrap();
    eprintln!("{}", device.info());
    let mut rng = Rng::new(1);
    let cloud = random_box(&mut rng, 2000, 0.05, [-1.0, -1.0, -1.0], 2.0);
    for opts in [
        SearchOptions::igm(HashFunction::Morton, TableSize::S2),
        SearchOptions::ugm(cloud.bounds().0, cloud.bounds().1),
    ] {
        let pos = Positions::upload(&device, opts.precision, &cloud.centres, &cloud.radii).unwrap();
        let mut cs = ContactSearch::new(&device, &opts, &pos).unwrap();
        cs.run(&pos).unwrap();
        let lists = cs.contacts().unwrap();
        let expected = brute_force_pairs(&cloud, opts.precision);
        eprintln!("{:?} pairs {} expected {} stats {:?}", cs.spec().method, lists.pairs().len(), expected.len(), cs.stats().unwrap());
        assert_eq!(lists.pairs(), expected);
    }
}
